# mismatch: the controller's model is wrong by 30 %: body mass m_c x 1.3 and body inertia
# I_c x 0.7 (model_scale; the plant keeps Table 1). The model error acts as a matched,
# state-dependent disturbance (M^ - M) dz/dt that the switching term must dominate.
# The opposite signs (m_c x 0.7, I_c x 1.3) are covered by test/test_scenarios.py.
controller_node:
  ros__parameters:
    model_scale: {m_c: 1.3, I_c: 0.7}
