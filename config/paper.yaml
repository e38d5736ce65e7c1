# The paper's scenario (paper.md §IV, Tables 1-2; resolutions of ../shared/paper/NOTES.md §5).
# ROS 2 parameter-file form: `--ros-args --params-file config/paper.yaml` configures all three
# nodes, and the offline runner reads this very file, so no number of the paper is written twice.
# Parameters under /** apply to every node; a node's own section overrides them.
/**:
  ros__parameters:
    use_sim_time: true
    control_rate_hz: 100.0          # controller rate; the plant holds each torque one period
    robot:                          # Table 1 (SI units); the plant's truth and the controller's model
      b: 0.39                       # half wheel separation [m]
      r: 0.16                       # wheel radius [m]
      d: 0.45                       # axle midpoint M to centre of mass C [m]
      l: 1.2                        # body length [m], footprint only
      m_c: 32.67                    # body mass [kg]
      m_w: 2.75                     # wheel mass [kg]
      I_c: 17.85                    # body inertia about its centre of mass C [kg m^2]
      I_w: 0.0135                   # wheel inertia about its axle [kg m^2]
      I_m: 0.0068                   # wheel inertia about a diameter [kg m^2]

plant_node:
  ros__parameters:
    rate_hz: 1000.0                 # RK4 rate
    initial_pose: {x: 0.22, y: 0.35, phi_deg: 30.0}   # Table 2: x_p, y_p, phi; at rest
    torque_limit_nm: 0.0            # per wheel; 0 = no limit
    wheel_friction: 0.0             # viscous, N m s/rad; 0 = frictionless
    disturbance:
      kind: none                    # none | constant | sinusoid | step
      offset: [0.0, 0.0]            # m/s^2, rad/s^2
      amplitude: [0.0, 0.0]
      frequency_hz: 0.0
      phase_rad: 0.0
      step: [0.0, 0.0]
      step_time_s: 0.0

controller_node:
  ros__parameters:
    law: ismc                       # ismc | computed_torque | computed_torque_high_gain
    switching: sign                 # sign (the paper) | sat | tanh
    boundary_layer: 0.01            # Phi for sat/tanh
    torque_limit_nm: 0.0            # per wheel; 0 = no limit (anti-windup acts when set)
    model_scale: {m_c: 1.0, I_c: 1.0}  # controller model = robot with these factors
    gains:                          # paper §IV
      C1: 10.0
      C2: 16.0
      C3: 0.9
      Q: [15.0, 20.0]
      P: [1.5, 1.7]
      K_v: [1.5, 1.5]

path_node:
  ros__parameters:
    start: {x: 0.25, y: 0.40, phi_deg: 0.0}   # Table 2: x_r, y_r; heading 0 (NOTES §5)
    speed_mps: 0.05                           # Table 2: v_r = 50 mm/s
    segments: ["line 2.0", "arc 2.0 90", "line 2.0", "arc 2.0 90", "line 2.0"]   # Fig. 3
