# range6: six quadrotors on a 15 m ring swap to the opposite side, hover to hover, over a
# range-limited radio (a link iff two vehicles are within 25 m).
#
# A template for a range network whose links change in flight: on the ring the second
# neighbours are 26 m apart (out of range); as the fleet converges on the centre every pair
# comes within range, and the links break again as they leave it. The certificate covers
# the network the fleet actually flies, not only the planned one: the "flown reachable
# set" row bounds the fleet's timing with every link that may differ from the plan (the
# planned distance within the vehicles' position errors of the range) treated as a bounded
# disturbance, iterated to a self-consistent bound (docs/math.md).
#
# What a user changes first:
# - network.range_m: the radio's range. Links whose planned distance stays near the range
#   for long (vehicles flying side by side at about that distance) make the certificate
#   refuse: it then says so and what to change;
# - the ring: starts and goals, and clearance (E) against the closest approach;
# - coordination.initial_gamma: how far each vehicle starts ahead on its path (s);
# - following.disturbances: the wind expected (nothing random here, so the one flight is
#   every flight of the model; use kind: random with a tracking_scenario for gusts).
name: range6
description: Six quadrotors on a 15 m ring swap sides, hover to hover, over a 25 m range radio whose links change in flight.
seed: 11

vehicle_defaults:
  limits: {v_min: 0.0, v_max: 12.0, a_max: 10.0}
  planning_limits: {v_min: 0.0, v_max: 6.0, a_max: 3.0}   # v_min 0: they start and end hovering
  start_velocity: [0, 0, 0]
  goal_velocity: [0, 0, 0]
  model: {type: quadrotor, preset: 1.5kg}

vehicles:
  - {name: r1, start: [15.0, 0.0, 10.0], goal: [-15.0, 0.0, 10.0]}
  - {name: r2, start: [7.5, 12.99, 10.0], goal: [-7.5, -12.99, 10.0]}
  - {name: r3, start: [-7.5, 12.99, 10.0], goal: [7.5, -12.99, 10.0]}
  - {name: r4, start: [-15.0, 0.0, 10.0], goal: [15.0, 0.0, 10.0]}
  - {name: r5, start: [-7.5, -12.99, 10.0], goal: [7.5, 12.99, 10.0]}
  - {name: r6, start: [7.5, -12.99, 10.0], goal: [-7.5, 12.99, 10.0]}

clearance: 2.0
arrival: {type: simultaneous}
geofence: {min: [-20, -20, 8], max: [20, 20, 12]}

planner:
  degree: 7
  objective: energy
  final_time: {type: fixed, value: 14.0}
  clearance_margin: auto      # plan at E + what timing and following may cost in flight

coordination:
  a: 1.0
  b: 2.0
  delta: 3.0
  initial_gamma: {r1: 0.05}   # r1 starts 50 ms ahead

network: {type: range, range_m: 25.0, qos_window_s: 1.0}

following:
  type: se3
  disturbances:
    thrust: {kind: sinusoid, bound: 0.1, frequency_hz: 0.3}
    moment: {kind: constant, bound: 0.0005}
