# Gain sweep of the paper's KC + ISMC (paper.md §IV gains; ../../shared/paper/NOTES.md §4-5).
# `twmr sweep config/sweeps/gains.yaml` — the nominal robot and start of Table 1-2, gains
# drawn around the paper's C1 = 10, C2 = 16, C3 = 0.9, Q = (15, 20), P = (1.5, 1.7),
# K_v = (1.5, 1.5). Q reaches past the sampled loop's stability limit Ts Q < 2 (200 /s at
# 100 Hz), so some variants blow up on purpose: they are listed as failed in summary.md.
description: >-
  Kinematic and ISMC gains around the paper's, on the nominal robot; Q up to 220 /s
  crosses the 100 Hz loop's stability limit (Ts Q < 2).
variants: 1000
seed: 7
parameters:
  controller_node.gains.C1: {uniform: [5.0, 15.0]}                  # [1/s]
  controller_node.gains.C2: {uniform: [8.0, 24.0]}                  # [1/m^2]
  controller_node.gains.C3: {uniform: [0.5, 1.5]}                   # [1/s]
  controller_node.gains.Q: {uniform: [[5.0, 5.0], [220.0, 220.0]]}  # [1/s]
  controller_node.gains.P: {loguniform: [[0.3, 0.3], [5.0, 5.0]]}   # [m/s^2, rad/s^2]
  controller_node.gains.K_v: {uniform: [[0.5, 0.5], [3.0, 3.0]]}    # [1/s]
