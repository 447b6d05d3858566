# crazyflie5: five Crazyflies in a lab cross a 6 m x 6 m room past a pillar, hover to hover.
#
# A template for a real indoor mission: every vehicle takes off from a hover at its start pad
# (start_velocity 0) and ends in a hover over its goal pad (goal_velocity 0), the fleet flies
# around a pillar in the middle of the room, inside the room's walls and under its ceiling,
# and keeps E = 0.35 m between any two vehicles at every instant. Crazyflie-sized limits come
# with the preset; the planner keeps an automatic clearance margin so that the separation
# that the certificate guarantees for the flown fleet is at least E.
name: crazyflie5
description: Five Crazyflies cross a lab past a pillar, hover to hover.
seed: 11

vehicle_defaults:
  limits: {v_min: 0.0, v_max: 2.0, a_max: 8.0}              # physical, Crazyflie 2.x class
  planning_limits: {v_min: 0.0, v_max: 1.0, a_max: 2.0}     # v_d,min = 0: hover ends allowed
  start_velocity: [0, 0, 0]
  goal_velocity: [0, 0, 0]
  start_acceleration: [0, 0, 0]
  goal_acceleration: [0, 0, 0]
  model: {type: quadrotor, preset: crazyflie}

vehicles:
  - {name: cf1, start: [-2.0, -2.4, 1.0], goal: [2.0, 2.4, 1.0]}
  - {name: cf2, start: [-1.0, -2.4, 1.0], goal: [1.0, 2.4, 1.0]}
  - {name: cf3, start: [0.0, -2.4, 1.0], goal: [0.0, 2.4, 1.0]}
  - {name: cf4, start: [1.0, -2.4, 1.0], goal: [-1.0, 2.4, 1.0]}
  - {name: cf5, start: [2.0, -2.4, 1.0], goal: [-2.0, 2.4, 1.0]}

clearance: 0.35
geofence: {min: [-3, -3, 0.3], max: [3, 3, 2.2]}
obstacles:
  - {type: cylinder, center: [0, 0, 0], radius: 0.25, height: 3.0}

planner:
  degree: 8
  objective: energy
  final_time: {type: fixed, value: 10.0}
  obstacle_clearance: 0.3
  clearance_margin: auto

coordination:
  a: 1.5
  b: 3.6
  delta: 1.0
  initial_gamma: {cf3: 0.02}

network: {type: all_to_all, qos_window_s: 1.0}

following:
  type: se3
  disturbances:
    thrust: {kind: random, bound: 0.002}
    moment: {kind: random, bound: 0.00001}
    seed: 5
  # rho, the bound on the fleet's position error, from independent flights of this
  # disturbance model: 59 flights bound it with probability >= 95 % at confidence
  # 95 %. The default, epsilon 0.01, flies 299 (minutes on two cores): use it, or a
  # declared tracking_bound_m, for a mission you fly.
  tracking_scenario: {epsilon: 0.05, confidence: 0.95}

simulation: {step_s: 0.001}
