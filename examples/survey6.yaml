# survey6: six survey quadrotors fly parallel lanes over a field, pass their end points at
# speed and arrive one after another.
#
# A template for a fly-through mission: each vehicle enters its lane at 5 m/s
# (start_velocity), leaves its end point at speed (no goal_velocity: the planner chooses it,
# at least planning_limits.v_min), and the arrivals are staggered by one second
# (arrival.offsets: t_i* = t* + offset_i). After its end point each vehicle brakes to a hover
# within planning_limits.a_max; that stop is certified with the plan (clearance, fence), so
# the fence must leave room beyond the end points (here 50 m downrange).
#
# What a user changes first:
# - the lanes: starts and goals (lane spacing against clearance E);
# - arrival.offsets: when each vehicle passes its end point, s after t*;
# - final_time and planning_limits.v_min / v_max: the survey speed;
# - following.disturbances: the wind expected (nothing random here, so the one flight is
#   every flight of the model; use kind: random with a tracking_scenario for gusts).
# coordination.gains: auto searches a, b, delta before certifying.
name: survey6
description: Six survey quadrotors fly parallel lanes over a field and pass their end points at speed, arriving one after another.
seed: 9

vehicle_defaults:
  limits: {v_min: 0.0, v_max: 12.0, a_max: 10.0}
  planning_limits: {v_min: 2.0, v_max: 6.0, a_max: 2.5}      # never slower than 2 m/s over the lane
  start_velocity: [5, 0, 0]      # enter the lane at speed; no goal_velocity: leave it at speed
  model: {type: quadrotor, preset: 1.5kg}

vehicles:
  - {name: s1, start: [0, 0, 30], goal: [120, 10, 30]}
  - {name: s2, start: [0, 12, 30], goal: [120, 22, 30]}
  - {name: s3, start: [0, 24, 30], goal: [120, 34, 30]}
  - {name: s4, start: [0, 36, 30], goal: [120, 46, 30]}
  - {name: s5, start: [0, 48, 30], goal: [120, 58, 30]}
  - {name: s6, start: [0, 60, 30], goal: [120, 70, 30]}

clearance: 3.0
arrival:
  type: offsets
  offsets: {s1: 0.0, s2: 1.0, s3: 2.0, s4: 3.0, s5: 4.0, s6: 5.0}
geofence: {min: [-10, -15, 20], max: [170, 85, 40]}   # room for the stops beyond the end points

planner:
  degree: 7
  objective: energy
  final_time: {type: fixed, value: 24.0}
  clearance_margin: auto

coordination:
  gains: auto
  initial_gamma: {s3: 0.02}   # s3 starts 20 ms ahead

network: {type: all_to_all, qos_window_s: 1.0}

following:
  type: se3
  disturbances:
    thrust: {kind: sinusoid, bound: 0.1, frequency_hz: 0.3}
    moment: {kind: constant, bound: 0.0005}
