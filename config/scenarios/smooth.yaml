# smooth: the paper's ISMC with a boundary layer, sat(S/Phi) with Phi = 0.01 (NOTES §4).
# Shows that the sign() limit cycle (about ±9 mm/s in v, ±15 N m in the torques at 50 Hz)
# disappears while tracking stays sub-millimetre. Valid because Ts (Q + P/Phi) = 0.01 (20 + 170)
# = 1.9 < 2 on the worst channel (ControllerConfig.boundary_layer_is_stable).
controller_node:
  ros__parameters:
    switching: sat
    boundary_layer: 0.01
