# slip: the MuJoCo plant on a floor of friction mu = 0.9, with 20 N m actuators (in the plant
# and the controller, as torque_limit). Each wheel carries about 127 N, so it grips up to
# mu N r = 18 N m: the saturated start-up slips for about half a second, then grips again.
# odom is the driver's dead reckoning from the wheel encoders, which cannot see the slip: it
# keeps the heading error of the start (about 1.9 deg) and the controller tracks the path in
# that rotated odom frame, so the true pose (ground_truth, where the metrics are taken)
# drifts away from the path in proportion to the distance travelled. The report plots
# odom - ground_truth. Without the torque limit the paper's start-up torque (92 N m) spins a
# wheel loose and the computed torque, which expects the robot's inertia behind each wheel
# and meets only I_w, drives it unstable: the plant stops with an error within 0.05 s.
plant_node:
  ros__parameters:
    engine: mujoco
    mujoco:
      friction: 0.9
    torque_limit_nm: 20.0
controller_node:
  ros__parameters:
    torque_limit_nm: 20.0
