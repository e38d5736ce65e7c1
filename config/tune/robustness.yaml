# Gain tuning over the Monte Carlo robustness variants of ../sweeps/robustness.yaml
# (paper.md §IV; ../../shared/paper/NOTES.md): `twmr tune config/tune/robustness.yaml`.
# The sweep part is that spec's (200 of its variants, the same in every trial); the tune
# section bounds every KC and ISMC gain around the paper's C1 = 10, C2 = 16, C3 = 0.9,
# Q = (15, 20), P = (1.5, 1.7), K_v = (1.5, 1.5). Q stays below the 100 Hz loop's stability
# limit Ts Q < 2 (200 /s). Cost: twmr_sim.tune.cost (default: 95th percentile of the error
# RMS over t > 10 s [mm] + 1e-4 mm per N m/s of mean torque total variation).
# Trials run in `exact` precision (no `precision:` here): the sweep spec's `fast` is checked
# against `exact` for the paper's gains only, not for the gains a tuner proposes.
description: >-
  KC + ISMC gains for the plant/model mismatch, matched disturbance and start heading of the
  robustness sweep.
variants: 200
seed: 2026
set:
  plant_node.disturbance.kind: sinusoid
parameters:
  plant_node.robot.m_c: {uniform: [30.0, 36.0]}
  plant_node.robot.I_c: {uniform: [16.0, 20.0]}
  plant_node.robot.d: {uniform: [0.40, 0.50]}
  controller_node.model_scale.m_c: {normal: [1.0, 0.05]}
  controller_node.model_scale.I_c: {normal: [1.0, 0.1]}
  plant_node.disturbance.offset: {uniform: [[-0.5, -0.5], [0.5, 0.5]]}
  plant_node.disturbance.amplitude: {uniform: [[0.0, 0.0], [0.5, 0.5]]}
  plant_node.disturbance.frequency_hz: {loguniform: [0.05, 2.0]}
  plant_node.disturbance.phase_rad: {uniform: [0.0, 6.283185307179586]}
  plant_node.initial_pose.phi_deg: {uniform: [0.0, 60.0]}
tune:
  trials: 60
  sampler: tpe
  seed: 1
  cost: {name: error_rms, quantile: 0.95, torque_tv_weight: 1.0e-4}
  bounds:
    controller_node.gains.C1: {loguniform: [2.0, 40.0]}     # [1/s]
    controller_node.gains.C2: {loguniform: [4.0, 64.0]}     # [1/m^2]
    controller_node.gains.C3: {loguniform: [0.2, 5.0]}      # [1/s]
    controller_node.gains.Q: {loguniform: [5.0, 150.0]}     # [1/s], each element
    controller_node.gains.P: {loguniform: [0.3, 6.0]}       # [m/s^2, rad/s^2]
    controller_node.gains.K_v: {loguniform: [0.3, 10.0]}    # [1/s]
