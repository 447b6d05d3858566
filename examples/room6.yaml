# room6: six quadrotors cross a cluttered warehouse bay between shelves and pillars, hover to hover.
#
# A template for an indoor mission among obstacles: two rows of shelving (boxes) and three
# pillars (cylinders) stand between the west and the east wall; three vehicles start at each
# wall and end at the other, crossing in the aisles. Every vehicle keeps obstacle_clearance
# from every obstacle and E from every other vehicle at every instant, inside the bay's walls
# and under its roof. The planner routes each vehicle through the free space first (a lattice
# search over the obstacles), then refines the routes into certified polynomials.
#
# What a user changes first:
# - obstacles: the room's layout (box: center and size; cylinder: base center, radius, height;
#   sphere; capsule), and obstacle_clearance for the vehicles' size and tracking error;
# - geofence: the room's walls, floor margin and ceiling;
# - the starts and goals, and final_time (more time lets the fleet go round, not over);
# - following.disturbances: the air in the room. This model has nothing random (a slow
#   sinusoid on thrust, a constant moment), so its one flight is every flight of it; for
#   random gusts use kind: random with a tracking_scenario (see crazyflie5.yaml).
# coordination.gains: auto searches a, b, delta before certifying; clearance_margin: auto
# plans with the room that the certificate says timing and following can take.
name: room6
description: Six quadrotors cross a cluttered warehouse bay between shelves and pillars, hover to hover.
seed: 21

vehicle_defaults:
  limits: {v_min: 0.0, v_max: 6.0, a_max: 8.0}               # physical limits
  planning_limits: {v_min: 0.0, v_max: 2.5, a_max: 2.0}      # what the plan may use indoors
  start_velocity: [0, 0, 0]
  goal_velocity: [0, 0, 0]
  start_acceleration: [0, 0, 0]
  goal_acceleration: [0, 0, 0]
  model: {type: quadrotor, preset: 1.5kg}

vehicles:
  - {name: w1, start: [-9, -5, 1.5], goal: [9, 5, 1.5]}
  - {name: w2, start: [-9, -1, 1.5], goal: [9, 1, 2.5]}
  - {name: w3, start: [-9, 3, 1.5], goal: [9, -3, 1.5]}
  - {name: e1, start: [9, -5, 2.5], goal: [-9, 5, 2.5]}
  - {name: e2, start: [9, -1, 1.5], goal: [-9, 1, 1.5]}
  - {name: e3, start: [9, 3, 2.5], goal: [-9, -3, 2.5]}

clearance: 0.8
geofence: {min: [-10, -7, 0.5], max: [10, 7, 3.8]}   # walls, 0.5 m above the floor, under the roof
obstacles:
  - {type: box, center: [-3, 3.5, 2], size: [6, 1.2, 4]}        # shelving, floor to roof
  - {type: box, center: [3, -3.5, 2], size: [6, 1.2, 4]}
  - {type: cylinder, center: [0, 0, 0], radius: 0.4, height: 4}  # pillars
  - {type: cylinder, center: [-5, -2, 0], radius: 0.4, height: 4}
  - {type: cylinder, center: [5, 2, 0], radius: 0.4, height: 4}

planner:
  degree: 8
  objective: energy
  final_time: {type: fixed, value: 16.0}
  obstacle_clearance: 0.5   # m from every obstacle surface
  clearance_margin: auto

coordination:
  gains: auto
  initial_gamma: {w2: 0.01}   # w2 starts 10 ms ahead

network: {type: all_to_all, qos_window_s: 1.0}

following:
  type: se3
  disturbances:
    thrust: {kind: sinusoid, bound: 0.02, frequency_hz: 0.5}
    moment: {kind: constant, bound: 0.0002}
