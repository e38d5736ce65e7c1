# disturbance_beyond_bound: a constant f = [2.5, 2.5] [m/s^2, rad/s^2], larger than the
# switching gains P = [1.5, 1.7], so the condition |f_i| < P_i of the paper's proof fails.
# What the theory then says (Eq. 25, dS/dt = f - Q S - P sign(S)): near S = 0 the switching
# term can no longer oppose f, so S = 0 is not reached, the sliding mode and its robustness
# guarantee are lost. S instead settles where the linear term takes over,
# Q_i S_i = f_i - P_i: S = (2.5 - 1.5)/15 = 0.067 m/s and (2.5 - 1.7)/20 = 0.04 rad/s.
# For a constant f that is not the end: with S constant, de_v/dt = -K_v e_v, so e_v -> 0
# (Q S plays the part of an integral action) and tracking survives, without chatter since
# S no longer crosses 0. A time-varying f beyond P would not be rejected.
plant_node:
  ros__parameters:
    disturbance:
      kind: constant
      offset: [2.5, 2.5]
