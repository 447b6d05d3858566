# A small, quick mission for the command-line tests: four vehicles swap corners of a 12 m square.
name: square4
seed: 1
vehicle_defaults:
  limits: {v_min: 0.0, v_max: 8.0, a_max: 8.0}
  planning_limits: {v_min: 0.3, v_max: 5.0, a_max: 4.0}
  model: {type: quadrotor, preset: 1.5kg}
vehicles:
  - {name: a, start: [-6, -6, 5], goal: [6, 6, 5]}
  - {name: b, start: [6, -6, 5], goal: [-6, 6, 5]}
  - {name: c, start: [6, 6, 5], goal: [-6, -6, 5]}
  - {name: d, start: [-6, 6, 5], goal: [6, -6, 5]}
clearance: 1.0
geofence: {min: [-10, -10, 0], max: [10, 10, 10]}
planner:
  degree: 6
  objective: energy
  margin: 0.05   # E (1 + margin) planned: room for the flight, whose gammas start 0.5 s apart
  final_time: {type: fixed, value: 5.0}
coordination: {a: 1.5, b: 3.6, delta: 3.0, initial_gamma: {a: 0.5, c: 0.2}}
network: {type: all_to_all, qos_window_s: 1.0}
following: {type: ideal}
simulation: {step_s: 0.01, duration_s: 6.0}
