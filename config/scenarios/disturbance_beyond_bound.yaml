# disturbance_beyond_bound: a constant f = [2.5, 2.5] [m/s^2, rad/s^2], larger than the
# switching gains P = [1.5, 1.7], so the matching condition |f_i| < P_i of the paper's proof
# fails. What the theory then says (Eq. 25, dS/dt = f - Q S - P sign(S)): S can no longer be
# held at 0 (near S = 0 the switching term is too weak to oppose f); the sliding mode is lost
# and S settles where the linear term takes over, Q_i |S_i| = |f_i| - P_i, i.e. about
# |S| = (2.5 - 1.5)/15 = 0.067 m/s and (2.5 - 1.7)/20 = 0.04 rad/s. The integral of e_v then
# keeps growing and e_v itself is pushed back towards zero, so tracking may survive
# with a bias, but the finite-time convergence guarantee is gone.
plant_node:
  ros__parameters:
    disturbance:
      kind: constant
      offset: [2.5, 2.5]
