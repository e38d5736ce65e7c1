# figure_eight_0p5: the tracking literature's benchmark, a lemniscate of Gerono 4 m x 2 m, two
# laps on its own time law (u = Omega t: fastest at the crossing, 0.5 m/s there; rest to rest
# on u with 0.5 m/s^2 and 1 m/s^3), ISMC with sat(S/Phi).
# The robot starts on the curve, at rest at its crossing, heading along it (45 deg). With the
# reference's accelerations in dz_d/dt (controller_node.accel_feedforward, the default) and
# without (--set controller_node.accel_feedforward=false): README, "Trajectories".
plant_node:
  ros__parameters:
    initial_pose: {x: 0.0, y: 0.0, phi_deg: 45.0}
controller_node:
  ros__parameters:
    switching: sat
    boundary_layer: 0.01
path_node:
  ros__parameters:
    path: figure_eight
    start: {x: 0.0, y: 0.0, phi_deg: 0.0}
    shape: {width_m: 4.0, height_m: 2.0, laps: 2.0}
    speed_mps: 0.5
    max_accel_mps2: 0.5
    max_jerk_mps3: 1.0
    timing: natural
    rest_to_rest: true
