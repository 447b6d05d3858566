# swap8: the scenario of Section V of Cichella et al. (IEEE T-ASE 2015).
#
# Eight quadrotors start on the perimeter of a 40 m x 40 m room (corners and edge midpoints),
# all at 10 m, and each flies to the opposite point at that height. They must arrive at the
# same time (at t ~ 8.8 s, as in the paper) and keep E = 1 m from each other at every instant. They coordinate over a
# range-limited network (a link iff two vehicles are within 20 m, Section V-B) and follow
# their paths with an SE(3) geometric controller under bounded disturbances; UAV 8 starts
# far from its reference (Section V-C).
#
# Copy this file to start a mission of your own: every key is optional except `vehicles`;
# units are SI (m, s, m/s, m/s^2, N, N m); `fleetsync validate FILE` checks it.
name: swap8
description: Section V of the paper - eight vehicles swap sides of a 40 m room.
seed: 7

# Settings every vehicle shares unless it overrides them.
vehicle_defaults:
  limits:            # physical limits: 0 <= v_min < v_d,min, v_d,max < v_max, a_d,max < a_max (1a)-(1b)
    v_min: 0.0
    v_max: 14.0
    a_max: 12.0
  planning_limits:   # desired limits the planner must meet: v_d,min, v_d,max, a_d,max
    v_min: 0.5
    v_max: 10.0
    a_max: 5.0
  model:
    type: quadrotor  # or: ideal
    preset: 1.5kg    # or: crazyflie; mass_kg, inertia_kg_m2, ... override a preset

vehicles:
  - {name: uav1, start: [-20, -20, 10], goal: [20, 20, 10]}
  - {name: uav2, start: [0, -20, 10], goal: [0, 20, 10]}
  - {name: uav3, start: [20, -20, 10], goal: [-20, 20, 10]}
  - {name: uav4, start: [20, 0, 10], goal: [-20, 0, 10]}
  - {name: uav5, start: [20, 20, 10], goal: [-20, -20, 10]}
  - {name: uav6, start: [0, 20, 10], goal: [0, -20, 10]}
  - {name: uav7, start: [-20, 20, 10], goal: [20, -20, 10]}
  - {name: uav8, start: [-20, 0, 10], goal: [20, 0, 10]}

clearance: 1.0               # E of (3): vehicles at least 1 m apart at every time, m
arrival: {type: simultaneous}   # or {type: offsets, offsets: {uav1: 0.0, uav2: 2.0}}
geofence: {min: [-25, -25, 10], max: [25, 25, 10]}   # min == max on z: constant height
obstacles: []                # e.g. [{type: sphere, center: [0, 0, 10], radius: 1.5}]

planner:
  degree: 8                  # Bezier degree N of every trajectory
  objective: energy          # energy (int ||x''||^2) | time | weighted
  # The fleet starts with the gamma offsets below and law (20) settles every gamma on t plus
  # their mean, 0.94 s; paths of 8.8 + 0.94 s therefore end at t ~ 8.8 s, the paper's arrival.
  final_time: {type: fixed, value: 9.74}   # or {type: free, min: 1, max: 60}

coordination:                # law (20): gamma_ddot = -b (gamma_dot - 1) - a L gamma - alpha
  a: 1.5
  b: 3.6
  delta: 3.0
  use_alpha: true
  initial_gamma: {uav1: 2.0, uav4: 3.0, uav6: 1.0, uav8: 1.5}   # the rest start at 0

network:
  type: range                # all_to_all | range | lossy | schedule
  range_m: 20.0              # a link iff ||x_i - x_j|| <= 20 m (Section V-B)
  qos_window_s: 1.0          # T of the PE condition (17)

following:
  type: se3                  # ideal (x = x_d) | se3 (quadrotor + geometric controller)
  disturbances:              # bounded input disturbances (Section V-C)
    thrust: {kind: random, bound: 1.0, frequency_hz: 2.0}     # N
    moment: {kind: random, bound: 0.02, frequency_hz: 2.0}    # N m
    seed: 7
  # rho, the bound on the fleet's position error, from independent flights of this
  # disturbance model: 59 flights bound it with probability >= 95 % at confidence
  # 95 %. The default, epsilon 0.01, flies 299 (minutes on two cores): use it, or a
  # declared tracking_bound_m, for a mission you fly.
  tracking_scenario: {epsilon: 0.05, confidence: 0.95}
  initial_offsets:           # initial displacement from the reference (behind on the path)
    uav8: {position: [-3.0, 2.0, 0.0]}
    uav3: {position: [5.0, -5.0, 0.0]}

simulation:
  step_s: 0.001              # 1 kHz fixed step
  duration_s: 11.0
