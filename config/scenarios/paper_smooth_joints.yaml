# paper_smooth_joints: the paper's path with curvature-continuous joints (kappa blended over
# 0.5 m at each joint, so omega_r never steps) and a rest-to-rest profile limited to
# 0.05 m/s^2, ISMC with sat(S/Phi). Read against `smooth` (the raw segments, same law): the
# largest |S| after the start transient and the torque steps at the joints (README,
# "Trajectories").
controller_node:
  ros__parameters:
    switching: sat
    boundary_layer: 0.01
path_node:
  ros__parameters:
    smooth_joints: true
    joint_length_m: 0.5
    max_accel_mps2: 0.05
    rest_to_rest: true
