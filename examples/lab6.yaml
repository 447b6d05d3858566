# lab6: six Crazyflies cross a lab between four pillars on a lossy radio, hover to hover.
#
# A template for a Crazyflie lab whose coordination messages go over a radio that drops
# packets: every link between two vehicles is lost with probability loss_probability,
# redrawn every update_period_s. The simulation flies the loss pattern of network.seed; a
# real flight draws its own, so the certificate certifies network.loss_scenario's N
# independent loss patterns (59 for epsilon 5 % at confidence 95 %) and the mission is
# certified only when every one of them keeps E: the guaranteed separation then holds for a
# flight's own pattern with probability >= 1 - epsilon, at that confidence.
#
# What a user changes first:
# - network.loss_probability and update_period_s: measure them on your radio (the
#   Crazyradio's packet loss at the lab's range, the rate the coordination state is sent);
# - obstacles: the pillars of your lab (cylinder: base center, radius, height), and
#   obstacle_clearance for the Crazyflie's size and tracking error;
# - geofence: the walls, the floor margin and the ceiling of the flight area;
# - the pads: starts and goals, and final_time;
# - following.disturbances: the air in the lab (here a constant thrust offset and a slow
#   moment sinusoid; kind: random for gusts).
name: lab6
description: Six Crazyflies cross a lab between four pillars on a lossy radio, hover to hover.
seed: 13

vehicle_defaults:
  limits: {v_min: 0.0, v_max: 2.0, a_max: 8.0}              # physical, Crazyflie 2.x class
  planning_limits: {v_min: 0.0, v_max: 1.0, a_max: 2.0}     # v_d,min = 0: hover ends allowed
  start_velocity: [0, 0, 0]
  goal_velocity: [0, 0, 0]
  start_acceleration: [0, 0, 0]
  goal_acceleration: [0, 0, 0]
  model: {type: quadrotor, preset: crazyflie}

vehicles:
  - {name: cf1, start: [-2.5, -2.4, 1.0], goal: [2.5, 2.4, 1.0]}
  - {name: cf2, start: [-1.5, -2.4, 1.0], goal: [1.5, 2.4, 1.2]}
  - {name: cf3, start: [-0.5, -2.4, 1.0], goal: [0.5, 2.4, 1.0]}
  - {name: cf4, start: [0.5, -2.4, 1.0], goal: [-0.5, 2.4, 1.2]}
  - {name: cf5, start: [1.5, -2.4, 1.0], goal: [-1.5, 2.4, 1.0]}
  - {name: cf6, start: [2.5, -2.4, 1.0], goal: [-2.5, 2.4, 1.2]}

clearance: 0.35
geofence: {min: [-3.2, -3, 0.3], max: [3.2, 3, 2.2]}
obstacles:
  - {type: cylinder, center: [-1.2, -0.8, 0], radius: 0.2, height: 3.0}
  - {type: cylinder, center: [1.2, -0.8, 0], radius: 0.2, height: 3.0}
  - {type: cylinder, center: [-1.2, 0.8, 0], radius: 0.2, height: 3.0}
  - {type: cylinder, center: [1.2, 0.8, 0], radius: 0.2, height: 3.0}

planner:
  degree: 8
  objective: energy
  final_time: {type: fixed, value: 12.0}
  obstacle_clearance: 0.3
  clearance_margin: auto

coordination:
  a: 1.5
  b: 3.6
  delta: 1.0
  initial_gamma: {cf3: 0.02}

network:
  type: lossy
  loss_probability: 0.1     # each link lost with this probability at every update
  update_period_s: 0.2      # the losses are redrawn this often
  seed: 3                   # the loss pattern the simulation flies
  qos_window_s: 1.0
  loss_scenario: {epsilon: 0.05, confidence: 0.95}

following:
  type: se3
  disturbances:
    thrust: {kind: constant, bound: 0.002}
    moment: {kind: sinusoid, bound: 0.00001, frequency_hz: 0.2}
  # rho, the bound on the fleet's position error, from 59 independent flights (their initial
  # states drawn): with probability >= 95 % at confidence 95 %. The default, epsilon 0.01,
  # flies 299; use it, or a declared tracking_bound_m, for a mission you fly.
  tracking_scenario: {epsilon: 0.05, confidence: 0.95}

simulation: {step_s: 0.001}
