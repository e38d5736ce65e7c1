# disturbance_sinusoid: f(t) = [1.0, 1.0] sin(2 pi 0.5 t) [m/s^2, rad/s^2], a time-varying
# matched disturbance still inside the switching bound (|f| <= 1.0 < P = [1.5, 1.7]).
# Shows ISMC rejecting a disturbance that no constant integral action can cancel.
plant_node:
  ros__parameters:
    disturbance:
      kind: sinusoid
      amplitude: [1.0, 1.0]
      frequency_hz: 0.5
      phase_rad: 0.0
