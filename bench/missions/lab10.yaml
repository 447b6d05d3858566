# lab10: ten Crazyflies cross a lab between four pillars on a lossy radio, hover to hover,
# for `python bench/certify.py --cases lab10` (issue 30's lossy-lab goal: the loss draws of
# a 10-vehicle lab certified in < 30 s).
#
# examples/lab6.yaml with ten vehicles 0.6 m apart on each side (goals alternating between
# 1.0 and 1.2 m), the same room, pillars, radio (each link lost with p = 0.1, redrawn every
# 0.2 s), gains, disturbances and scenarios: the certify stage certifies 59 loss
# realisations besides the one flown, in each round of the safety chain. Not an example.
name: lab10
description: Ten Crazyflies cross a lab between four pillars on a lossy radio, hover to hover.
seed: 13
vehicle_defaults:
  limits: {v_min: 0.0, v_max: 2.0, a_max: 8.0}
  planning_limits: {v_min: 0.0, v_max: 1.0, a_max: 2.0}
  start_velocity: [0, 0, 0]
  goal_velocity: [0, 0, 0]
  start_acceleration: [0, 0, 0]
  goal_acceleration: [0, 0, 0]
  model: {type: quadrotor, preset: crazyflie}
vehicles:
  - {name: cf1, start: [-2.7, -2.4, 1.0], goal: [2.7, 2.4, 1.0]}
  - {name: cf2, start: [-2.1, -2.4, 1.0], goal: [2.1, 2.4, 1.2]}
  - {name: cf3, start: [-1.5, -2.4, 1.0], goal: [1.5, 2.4, 1.0]}
  - {name: cf4, start: [-0.9, -2.4, 1.0], goal: [0.9, 2.4, 1.2]}
  - {name: cf5, start: [-0.3, -2.4, 1.0], goal: [0.3, 2.4, 1.0]}
  - {name: cf6, start: [0.3, -2.4, 1.0], goal: [-0.3, 2.4, 1.2]}
  - {name: cf7, start: [0.9, -2.4, 1.0], goal: [-0.9, 2.4, 1.0]}
  - {name: cf8, start: [1.5, -2.4, 1.0], goal: [-1.5, 2.4, 1.2]}
  - {name: cf9, start: [2.1, -2.4, 1.0], goal: [-2.1, 2.4, 1.0]}
  - {name: cf10, start: [2.7, -2.4, 1.0], goal: [-2.7, 2.4, 1.2]}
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
  loss_probability: 0.1
  update_period_s: 0.2
  seed: 3
  qos_window_s: 1.0
  loss_scenario: {epsilon: 0.05, confidence: 0.95}
following:
  type: se3
  disturbances:
    thrust: {kind: constant, bound: 0.002}
    moment: {kind: sinusoid, bound: 0.00001, frequency_hz: 0.2}
  tracking_scenario: {epsilon: 0.05, confidence: 0.95}
simulation: {step_s: 0.001}
