# paper-vb: Section V-B of Cichella et al. (IEEE T-ASE 2015), the range network certified end
# to end (issue 30's goal), for `python bench/certify.py --cases paper-vb`.
#
# swap8's geometry (eight quadrotors swap sides of a 40 m room at 10 m), hover to hover in
# 12 s, over the paper's range network (a link iff two vehicles are within 20 m: the links
# change as the fleet crosses), with ideal following (rho = 0, proved) and initial gamma
# errors of +-0.05 s about their mean. The certificate that covers this flight is the
# reachable set over the flown range network; the clearance margin is found by the safety
# chain (auto). Not an example: certifying it takes minutes.
name: paper-vb
description: Section V-B - eight vehicles swap sides of a 40 m room over a 20 m radio.
seed: 7
vehicle_defaults:
  limits: {v_min: 0.0, v_max: 14.0, a_max: 12.0}
  planning_limits: {v_min: 0.0, v_max: 10.0, a_max: 5.0}
  model: {type: quadrotor, preset: 1.5kg}
  start_velocity: [0, 0, 0]
  goal_velocity: [0, 0, 0]
vehicles:
  - {name: uav1, start: [-20, -20, 10], goal: [20, 20, 10]}
  - {name: uav2, start: [0, -20, 10], goal: [0, 20, 10]}
  - {name: uav3, start: [20, -20, 10], goal: [-20, 20, 10]}
  - {name: uav4, start: [20, 0, 10], goal: [-20, 0, 10]}
  - {name: uav5, start: [20, 20, 10], goal: [-20, -20, 10]}
  - {name: uav6, start: [0, 20, 10], goal: [0, -20, 10]}
  - {name: uav7, start: [-20, 20, 10], goal: [20, -20, 10]}
  - {name: uav8, start: [-20, 0, 10], goal: [20, 0, 10]}
clearance: 1.0
geofence: {min: [-25, -25, 10], max: [25, 25, 10]}
planner:
  degree: 8
  objective: energy
  final_time: {type: fixed, value: 12.0}
  clearance_margin: auto
coordination:
  initial_gamma: {uav1: 0.1, uav6: 0.1, uav2: 0.05, uav3: 0.05, uav5: 0.05, uav7: 0.05}
network: {type: range, range_m: 20.0, qos_window_s: 1.0}
following: {type: ideal}
simulation: {step_s: 0.001, duration_s: 14.0}
