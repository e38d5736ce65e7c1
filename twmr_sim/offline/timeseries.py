# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The ``timeseries.csv`` row: one rule for the offline runner, the ROS graph and the report."""
from __future__ import annotations

from typing import Sequence, Tuple

from twmr_control.core.tracking import tracking_error

TIMESERIES_COLUMNS = ('t', 'x', 'y', 'phi', 'v', 'omega', 'x_r', 'y_r', 'phi_r', 'v_r',
                      'omega_r', 'e1', 'e2', 'e3', 's1', 's2', 'tau_r', 'tau_l')


def timeseries_row(t: float, state: Sequence[float], reference: Sequence[float],
                   surfaces: Tuple[float, float], torques: Tuple[float, float]
                   ) -> Tuple[float, ...]:
    """One row of ``TIMESERIES_COLUMNS``.

    Args:
        t: Time of the row [s].
        state: True state of M; its first five entries are x [m], y [m], φ [rad] in the odom
            frame, v [m/s], ω [rad/s].
        reference: Reference R at ``t``: x_r [m], y_r [m], φ_r [rad], v_r [m/s], ω_r [rad/s].
        surfaces: Sliding surfaces (S1 [m/s], S2 [rad/s]) of the controller's last step.
        torques: Wheel torques (τ_right, τ_left) in force from ``t`` [N·m].

    Returns:
        ``(t, x, y, φ, v, ω, x_r, y_r, φ_r, v_r, ω_r, e1, e2, e3, S1, S2, τ_r, τ_l)``, the
        errors (Eq. 13) of the true state.
    """
    x, y, phi, v, omega = state[:5]
    e1, e2, e3 = tracking_error(x, y, phi, reference[0], reference[1], reference[2])
    return (t, x, y, phi, v, omega, *reference, e1, e2, e3, *surfaces, *torques)
