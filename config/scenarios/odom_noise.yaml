# odom_noise: the controller sees noisy wheel odometry (twmr_sim/odometry.py): white
# Gaussian noise of 1 mm on x and y, 0.002 rad (0.11 deg) on the heading and 0.02 rad/s on
# each wheel speed (about 1.6 mm/s on v through T^-1). Metrics stay on the true state.
# Shows how much of the measurement noise the KC + ISMC loop passes to the robot.
plant_node:
  ros__parameters:
    odom_noise:
      position_m: 0.001
      heading_rad: 0.002
      wheel_speed_rad_s: 0.02
    seed: 1
