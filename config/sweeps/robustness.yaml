# Monte Carlo robustness of the paper's KC + ISMC (paper.md §IV; ../../shared/paper/NOTES.md).
# `twmr sweep config/sweeps/robustness.yaml` — the true robot, the controller's model of it,
# a matched disturbance and the start heading all vary; gains stay at the paper's.
# Names are the dotted ROS parameter names of `--set`; variant i's value of a parameter
# depends only on (seed, name, i).
description: >-
  Plant/model mismatch, matched disturbance and start heading around the paper's scenario
  (Table 1-2 robot, 100 Hz ISMC with sign switching, the Fig. 3 path).
# base: ../paper.yaml             # ROS 2 parameter file; default: the installed config/paper.yaml
variants: 1000
seed: 2026
# One RK4 step per 10 ms control period instead of ten (twmr_sim.batch.engine.plant_steps):
# 3.5x less CPU. test_precision.py runs these 1000 variants in both precisions and holds
# every error RMS and max to 1 % and every settling time to one period of `exact` (they
# agree to ~5e-7). Edit the distributions and that check no longer covers them: run
# `--precision exact` (bitwise equal to single runs) to compare.
precision: fast
set:                              # fixed for every variant, like --set
  plant_node.disturbance.kind: sinusoid   # f = offset + amplitude sin(2 pi f t + phase)
parameters:
  plant_node.robot.m_c: {uniform: [30.0, 36.0]}              # true body mass [kg] (Table 1: 32.67)
  plant_node.robot.I_c: {uniform: [16.0, 20.0]}              # true body inertia [kg m^2] (17.85)
  plant_node.robot.d: {uniform: [0.40, 0.50]}                # true C.o.M. offset [m] (0.45)
  controller_node.model_scale.m_c: {normal: [1.0, 0.05]}    # model m_c / Table 1 m_c
  controller_node.model_scale.I_c: {normal: [1.0, 0.1]}     # model I_c / Table 1 I_c
  plant_node.disturbance.offset: {uniform: [[-0.5, -0.5], [0.5, 0.5]]}   # [m/s^2, rad/s^2]
  plant_node.disturbance.amplitude: {uniform: [[0.0, 0.0], [0.5, 0.5]]}  # [m/s^2, rad/s^2]
  plant_node.disturbance.frequency_hz: {loguniform: [0.05, 2.0]}         # [Hz]
  plant_node.disturbance.phase_rad: {uniform: [0.0, 6.283185307179586]}  # [rad]
  plant_node.initial_pose.phi_deg: {uniform: [0.0, 60.0]}    # start heading [deg] (Table 2: 30)
