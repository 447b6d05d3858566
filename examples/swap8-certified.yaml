# swap8-certified: the geometry of Section V flown as a mission the tool can promise.
#
# The same eight quadrotors, room, height, E = 1 m and gains as swap8.yaml, over the all-to-all
# network of Section V-A, with what closes the safety chain of Theorem 1 and Remark 6:
# - a network the flown fleet cannot change: a range-limited one (swap8.yaml, Section V-B)
#   links the *flown* positions, and on these crossing paths its links within the timing and
#   tracking errors of R = 20 m differ from the planned ones for about 28 s of link-time,
#   far beyond what the certificate tolerates (about 0.06 s; `fleetsync certify` prints both);
# - initial coordination errors of a few thousandths of a second (the paper's 1-3 s are about
#   175 times what bound (21) admits for any gains, see swap8.yaml), and no initial
#   displacement from the references;
# - the disturbances of a calm flight;
# - planner.clearance_margin: auto, so the plan keeps E plus the separation that timing and
#   following can take (Remark 6, with rho measured in the closed-loop simulation).
# `fleetsync run examples/swap8-certified.yaml` then certifies the coordination, guarantees a
# separation of at least E for the plan that is flown, and the flight verdict passes.
name: swap8-certified
description: Section V's geometry with initial errors, margin and disturbances that close the safety chain.
seed: 7

# Settings every vehicle shares unless it overrides them.
vehicle_defaults:
  limits:            # physical limits: 0 <= v_min < v_d,min, v_d,max < v_max, a_d,max < a_max (1a)-(1b)
    v_min: 0.0
    v_max: 14.0
    a_max: 12.0
  goal_velocity: [0, 0, 0]     # end hovering over the goal (needs v_d,min = 0, below)
  goal_acceleration: [0, 0, 0]
  planning_limits:   # desired limits the planner must meet: v_d,min, v_d,max, a_d,max
    v_min: 0.0
    v_max: 8.0       # 2 m/s lower than swap8: the room (21) needs for the catch-up of law (20)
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
  final_time: {type: fixed, value: 12.0}   # slower than the paper's 8.8 s: room for (21)
  clearance_margin: auto     # plan at E + what timing and following can take (Remark 6)

coordination:                # law (20): gamma_ddot = -b (gamma_dot - 1) - a L gamma - alpha
  a: 1.5
  b: 3.6
  delta: 3.0
  use_alpha: true
  initial_gamma: {uav1: 0.005, uav4: 0.01, uav8: 0.0025}   # s; the rest start at 0

network:
  type: all_to_all           # all_to_all | range | lossy | schedule (Section V-A)
  qos_window_s: 1.0          # T of the PE condition (17)

following:
  type: se3                  # ideal (x = x_d) | se3 (quadrotor + geometric controller)
  disturbances:              # bounded input disturbances (Section V-C)
    thrust: {kind: random, bound: 0.05, frequency_hz: 2.0}    # N
    moment: {kind: random, bound: 0.001, frequency_hz: 2.0}   # N m
    seed: 7
  # rho, the bound on the fleet's position error, from independent flights of this
  # disturbance model: 59 flights bound it with probability >= 95 % at confidence
  # 95 %. The default, epsilon 0.01, flies 299 (minutes on two cores): use it, or a
  # declared tracking_bound_m, for a mission you fly.
  tracking_scenario: {epsilon: 0.05, confidence: 0.95}

simulation:
  step_s: 0.001              # 1 kHz fixed step
  duration_s: 14.0
