# orbit2: the flight test of Section VI (Fig. 10) of Cichella et al.
#
# Two quadrotors fly the same horizontal circle of radius 2 m at constant speed. They are
# separated by a phase on the orbit that the ground station changes during the flight:
# 180 deg, then 90 deg, then 180 deg, then 270 deg. The paths are given (not planned); the
# coordination law (20) with desired offsets gamma_1 - gamma_2 = d(t) moves the vehicles to
# each new phase separation.
#
# On a circle of radius r flown at speed v, a phase of phi degrees is a path-time offset of
# (phi / 360) * (2 pi r / v) seconds: here 2 pi * 2 / 1 = 12.566 s per revolution.
name: orbit2
description: Flight test of Fig. 10 - phase-on-orbit changes between two vehicles.
seed: 3

vehicle_defaults:
  # a_max: a Crazyflie's thrust-to-weight of 2.3 allows about 20 m/s^2 at constant height;
  # catching up a quarter revolution with the flight test's gains commands about 9.5 m/s^2
  limits: {v_min: 0.0, v_max: 3.0, a_max: 12.0}
  planning_limits: {v_min: 0.5, v_max: 1.2, a_max: 0.8}
  model: {type: quadrotor, preset: crazyflie}

vehicles:
  - {name: uav1, start: [2, 0, 1], goal: [2, 0, 1]}
  - {name: uav2, start: [-2, 0, 1], goal: [-2, 0, 1]}

clearance: 0.5
geofence: {min: [-4, -4, 0], max: [4, 4, 3]}

# The same circle for both; uav2 starts half a revolution ahead (180 deg of phase).
paths:
  uav1: {type: circle, center: [0, 0, 1], radius: 2.0, speed: 1.0, phase_deg: 0, duration: 160}
  uav2: {type: circle, center: [0, 0, 1], radius: 2.0, speed: 1.0, phase_deg: 180, duration: 160}

coordination:
  a: 3.0                     # the flight test's gains (Section VI)
  b: 5.0
  delta: 5.0
  # Desired offsets d_i of gamma_i - gamma_j = d_i - d_j, s: a path-time offset of d s
  # changes the phase separation by d / 12.566 s * 360 deg (from the 180 deg of the paths).
  offsets:
    - {t: 0, offsets: {uav2: 0.0}}          # 180 deg
    - {t: 40, offsets: {uav2: -3.1416}}     # 90 deg, for 14 s as in the flight test
    - {t: 54, offsets: {uav2: 0.0}}         # 180 deg
    - {t: 90, offsets: {uav2: 3.1416}}      # 270 deg

network: {type: all_to_all, qos_window_s: 1.0}

following:
  type: se3

simulation:
  step_s: 0.002
  duration_s: 130.0
