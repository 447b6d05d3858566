# show36: a drone-show transition, 36 drones from a grid to a vertical ring, hover to hover.
#
# A template for a show: each drone holds a hover at its grid point (start_velocity 0) and
# ends in a hover at its place on the ring (goal_velocity 0); every pair keeps E = 1.2 m at
# every instant of the transition, inside the show's fence. The drones were assigned to ring
# places by the least total squared distance (scipy.optimize.linear_sum_assignment); list
# your own assignment in `vehicles`.
#
# What a user changes first:
# - the formation: the starts and goals (and the fence around them);
# - final_time: the transition's length (a shorter one needs a larger planning_limits.v_max
#   and a_max, within the drones' limits);
# - clearance E, for the drones' size and their positioning error;
# - following.disturbances: the wind the show expects. This model has nothing random (a
#   steady gust on thrust and a constant moment), so its one flight is every flight of it
#   and rho is that flight's error; for gusts, use kind: random with a tracking_scenario
#   (independent flights: a campaign of minutes at this size).
# coordination: the paper's gains. With them the full-state certificate's bound (21) does not
# admit this fleet's tracking error, but the reachable set of the coordination dynamics,
# which bounds the pairs' timing gaps directly, certifies the show (1.52 m guaranteed for
# E = 1.2 m). gains: auto would search a, b, delta first (it scores gains by (21), and here
# finds none better for the reachable set, at five times the certify time).
name: show36
description: 36 show drones move from a 6 x 6 grid to a ring of 12 m radius, hover to hover.
seed: 3

vehicle_defaults:
  limits: {v_min: 0.0, v_max: 8.0, a_max: 8.0}               # physical limits of a 1.5 kg show drone
  planning_limits: {v_min: 0.0, v_max: 4.0, a_max: 2.5}      # what the plan may use (v_d,min = 0: hovers)
  start_velocity: [0, 0, 0]
  goal_velocity: [0, 0, 0]
  start_acceleration: [0, 0, 0]
  goal_acceleration: [0, 0, 0]
  model: {type: quadrotor, preset: 1.5kg}

vehicles:
  - {name: d01, start: [-6.25, -6.25, 5], goal: [-11.276, 0, 24.104]}
  - {name: d02, start: [-6.25, -3.75, 5], goal: [-11.818, 0, 17.916]}
  - {name: d03, start: [-6.25, -1.25, 5], goal: [-11.276, 0, 15.896]}
  - {name: d04, start: [-6.25, 1.25, 5], goal: [-10.392, 0, 26]}
  - {name: d05, start: [-6.25, 3.75, 5], goal: [-11.818, 0, 22.084]}
  - {name: d06, start: [-6.25, 6.25, 5], goal: [-12, 0, 20]}
  - {name: d07, start: [-3.75, -6.25, 5], goal: [-6, 0, 9.608]}
  - {name: d08, start: [-3.75, -3.75, 5], goal: [-10.392, 0, 14]}
  - {name: d09, start: [-3.75, -1.25, 5], goal: [-7.713, 0, 10.807]}
  - {name: d10, start: [-3.75, 1.25, 5], goal: [-9.193, 0, 27.713]}
  - {name: d11, start: [-3.75, 3.75, 5], goal: [-7.713, 0, 29.193]}
  - {name: d12, start: [-3.75, 6.25, 5], goal: [-9.193, 0, 12.287]}
  - {name: d13, start: [-1.25, -6.25, 5], goal: [-4.104, 0, 31.276]}
  - {name: d14, start: [-1.25, -3.75, 5], goal: [-2.084, 0, 31.818]}
  - {name: d15, start: [-1.25, -1.25, 5], goal: [-4.104, 0, 8.724]}
  - {name: d16, start: [-1.25, 1.25, 5], goal: [-2.084, 0, 8.182]}
  - {name: d17, start: [-1.25, 3.75, 5], goal: [0, 0, 32]}
  - {name: d18, start: [-1.25, 6.25, 5], goal: [-6, 0, 30.392]}
  - {name: d19, start: [1.25, -6.25, 5], goal: [4.104, 0, 31.276]}
  - {name: d20, start: [1.25, -3.75, 5], goal: [4.104, 0, 8.724]}
  - {name: d21, start: [1.25, -1.25, 5], goal: [2.084, 0, 8.182]}
  - {name: d22, start: [1.25, 1.25, 5], goal: [-0, 0, 8]}
  - {name: d23, start: [1.25, 3.75, 5], goal: [6, 0, 9.608]}
  - {name: d24, start: [1.25, 6.25, 5], goal: [2.084, 0, 31.818]}
  - {name: d25, start: [3.75, -6.25, 5], goal: [9.193, 0, 27.713]}
  - {name: d26, start: [3.75, -3.75, 5], goal: [9.193, 0, 12.287]}
  - {name: d27, start: [3.75, -1.25, 5], goal: [7.713, 0, 29.193]}
  - {name: d28, start: [3.75, 1.25, 5], goal: [6, 0, 30.392]}
  - {name: d29, start: [3.75, 3.75, 5], goal: [7.713, 0, 10.807]}
  - {name: d30, start: [3.75, 6.25, 5], goal: [10.392, 0, 14]}
  - {name: d31, start: [6.25, -6.25, 5], goal: [12, 0, 20]}
  - {name: d32, start: [6.25, -3.75, 5], goal: [11.276, 0, 15.896]}
  - {name: d33, start: [6.25, -1.25, 5], goal: [11.818, 0, 22.084]}
  - {name: d34, start: [6.25, 1.25, 5], goal: [10.392, 0, 26]}
  - {name: d35, start: [6.25, 3.75, 5], goal: [11.276, 0, 24.104]}
  - {name: d36, start: [6.25, 6.25, 5], goal: [11.818, 0, 17.916]}

clearance: 1.2
geofence: {min: [-16, -10, 2], max: [16, 10, 35]}   # the show's airspace, m

planner:
  degree: 7
  objective: energy
  final_time: {type: fixed, value: 20.0}
  clearance_margin: auto

coordination:
  a: 1.5
  b: 3.6
  delta: 3.0
  initial_gamma: {d01: 0.01}   # d01 starts 10 ms ahead (a late start message)

network: {type: all_to_all, qos_window_s: 1.0}   # a show radio: every drone hears every other

following:
  type: se3
  disturbances:
    thrust: {kind: sinusoid, bound: 0.05, frequency_hz: 0.2}
    moment: {kind: constant, bound: 0.0003}
