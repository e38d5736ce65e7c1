# disturbance_constant: a constant matched disturbance f = [0.5 m/s^2, 0.5 rad/s^2]
# (tau_d = M T f, NOTES §1), inside the switching bound P = [1.5, 1.7]. Theory (Eq. 25):
# S dS/dt = S f - Q S^2 - P |S| < 0 while |f| < P, so the sliding mode rejects it exactly and
# ISMC keeps tracking; computed torque (u = K_v e_v) has no integral and no switching
# term, so it is left with a velocity error of about f / K_v and the robot drifts off the path.
plant_node:
  ros__parameters:
    disturbance:
      kind: constant
      offset: [0.5, 0.5]
