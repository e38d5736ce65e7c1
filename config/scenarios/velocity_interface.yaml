# velocity_interface: a robot that takes only velocities (a diff_drive_controller base). The
# controller sends the kinematic controller's (v_d, omega_d) (Eq. 18) on cmd_vel within its
# speed and acceleration limits; the plant's wheel velocity servos follow with a 50 ms lag.
controller_node:
  ros__parameters:
    output: twist
plant_node:
  ros__parameters:
    input: velocity
    wheel_servo_tau_s: 0.05
