# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Properties over the declared parameter ranges (hypothesis).

The controller always returns finite, limited torques; anti-windup never lets a blocked
integral grow; the odometry channel and the brake keep their contracts for any robot.
"""
from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np

from twmr_control.core.controller import (
    control_step,
    ControllerConfig,
    ControllerState,
    Gains,
    LAWS,
    Measurement,
    SWITCHING,
)
from twmr_control.core.robot import RobotParameters
from twmr_control.core.trajectory import ReferencePoint
from twmr_sim.plant.odometry import OdometryChannel, OdometryFaults
from twmr_sim.plant.simulator import Plant, PlantConfig

PROPERTY = settings(max_examples=200, deadline=None)


def floats(low: float, high: float) -> st.SearchStrategy:
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


# Declared ranges: b, r, l, m_c, I_c, I_w > 0; m_w, I_m >= 0; d any finite (robot.py),
# bounded here to physically meaningful magnitudes.
robots = st.builds(
    RobotParameters, b=floats(0.02, 2.0), r=floats(0.01, 1.0), d=floats(-1.0, 1.0),
    l=floats(0.05, 3.0), m_c=floats(0.1, 1000.0), m_w=floats(0.0, 50.0),
    I_c=floats(0.001, 1000.0), I_w=floats(1e-5, 10.0), I_m=floats(0.0, 10.0))

# Gains: C1, C2, C3 > 0; Q, P >= 0; K_v > 0 (controller.Gains.from_mapping).
positive_gain = floats(1e-3, 1e3)
pair = st.tuples
gains = st.builds(Gains, C1=positive_gain, C2=positive_gain, C3=positive_gain,
                  Q=pair(floats(0.0, 1e3), floats(0.0, 1e3)),
                  P=pair(floats(0.0, 1e3), floats(0.0, 1e3)),
                  K_v=pair(positive_gain, positive_gain))

configs = st.builds(
    ControllerConfig, gains=gains, model=robots, law=st.sampled_from(LAWS),
    switching=st.sampled_from(SWITCHING), boundary_layer=floats(1e-4, 10.0),
    torque_limit_nm=st.one_of(st.just(0.0), floats(0.01, 1000.0)),
    rate_hz=floats(1.0, 1000.0))

# One measurement and its reference: pose [m, rad], speeds [m/s, rad/s], any heading.
samples = st.tuples(
    floats(-1e3, 1e3), floats(-1e3, 1e3), floats(-100.0, 100.0),   # x, y, φ
    floats(-20.0, 20.0), floats(-20.0, 20.0),                      # v, ω
    floats(-1e3, 1e3), floats(-1e3, 1e3), floats(-100.0, 100.0),   # x_r, y_r, φ_r
    floats(-5.0, 5.0), floats(-5.0, 5.0))                          # v_r, ω_r


@PROPERTY
@given(config=configs, steps=st.lists(st.tuples(floats(0.0, 1.0), samples),
                                      min_size=1, max_size=6))
def test_control_step_returns_finite_limited_torques(config, steps):
    state = ControllerState()
    t = 0.0
    for dt, sample in steps:
        t += dt
        output = control_step(state, config, t, Measurement(*sample[:5]),
                              ReferencePoint(*sample[5:]))
        assert all(math.isfinite(value) for value in output[:13]), output
        if config.torque_limit_nm > 0.0:
            limit = config.torque_limit_nm
            assert abs(output.tau_r) <= limit and abs(output.tau_l) <= limit
        assert math.isfinite(state.integral1) and math.isfinite(state.integral2)


@PROPERTY
@given(config=configs, steps=st.lists(st.tuples(floats(1e-4, 1.0), samples),
                                      min_size=2, max_size=6))
def test_a_blocked_integral_never_grows(config, steps):
    """Conditional integration: after a clipped command no integral channel grows."""
    state = ControllerState()
    t = 0.0
    for dt, sample in steps:
        t += dt
        before = (abs(state.integral1), abs(state.integral2))
        blocked = config.torque_limit_nm > 0.0 and bool(state.prev_saturated)
        control_step(state, config, t, Measurement(*sample[:5]), ReferencePoint(*sample[5:]))
        if blocked:
            assert abs(state.integral1) <= before[0] and abs(state.integral2) <= before[1]


@PROPERTY
@given(robot=robots, latency_periods=st.integers(0, 5),
       states=st.lists(st.tuples(*[floats(-10.0, 10.0)] * 7), min_size=1, max_size=12))
def test_noise_free_channel_is_the_delayed_truth(robot, latency_periods, states):
    period = 10_000_000
    channel = OdometryChannel(OdometryFaults(latency_s=latency_periods * period * 1e-9),
                              period, robot)
    for k, state in enumerate(states):
        measurement = channel.measure(k * period, state)
        if k < latency_periods:
            assert measurement is None
        else:
            assert measurement == ((k - latency_periods) * period, states[k - latency_periods])


@PROPERTY
@given(robot=robots, brake=floats(0.1, 100.0), v=floats(-3.0, 3.0), omega=floats(-3.0, 3.0))
def test_brake_torque_is_bounded_and_opposes_the_wheel(robot, brake, v, omega):
    plant = Plant(PlantConfig(robot=robot))
    plant.state = (0.0, 0.0, 0.0, v, omega, 0.0, 0.0)
    tau = np.array(plant.timeout_torque('brake', brake))
    eta = np.array([(v + robot.b * omega) / robot.r, (v - robot.b * omega) / robot.r])
    assert (np.abs(tau) <= brake).all()
    assert (tau * eta <= 0.0).all()
    assert plant.timeout_torque('zero', brake) == (0.0, 0.0)
