# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The goal check: the trajectory has ended and the robot stands at its end.

At the goal when R is at rest (v_r = ω_r = 0, the trajectory over), the robot is within
``xy`` of R and within ``yaw`` of its heading (Eq. 13's errors: √(e1² + e2²), |e3|), and it
stands: |v| and |ω| within ``stopped``. The controller node applies it to each step after
the end time that ``path_node/goal`` announces; ``twmr_sim.offline.metrics.time_to_goal``
applies it to a run's time series, from the start of the reference's final rest.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from twmr_control.core.array_math import NUMPY
from twmr_control.core.schema import Param
from twmr_control.core.tracking import tracking_error


class GoalTolerance(NamedTuple):
    """How close is at the goal: position [m], heading [rad], speeds [m/s and rad/s]."""

    xy: float = 0.01
    yaw: float = 0.02
    stopped: float = 0.01


_DEFAULT = GoalTolerance()
GOAL_PARAMS = (
    Param('goal_xy_tolerance', 'double', _DEFAULT.xy, 'goal: largest distance of M '
          'from the end of the trajectory [m]', 0.0, 1.0e3, low_open=True),
    Param('goal_yaw_tolerance', 'double', _DEFAULT.yaw, 'goal: largest heading error '
          'at the end [rad]', 0.0, 3.2, low_open=True),
    Param('goal_stopped_velocity', 'double', _DEFAULT.stopped, 'goal: at rest when |v| '
          '[m/s] and |omega| [rad/s] are at most this', 0.0, 1.0e3, low_open=True),
)


def at_goal(x: Any, y: Any, phi: Any, v: Any, omega: Any, x_r: Any, y_r: Any, phi_r: Any,
            v_r: Any, omega_r: Any, tolerance: GoalTolerance) -> Any:
    """Whether M is at the goal R (module docstring); floats or numpy arrays.

    Args:
        x: x of M in odom [m] (y, φ likewise [m, rad]).
        y: y of M [m].
        phi: Heading of M [rad].
        v: Linear velocity of M [m/s].
        omega: Angular velocity of M [rad/s].
        x_r: x of R [m].
        y_r: y of R [m].
        phi_r: Heading of R [rad].
        v_r: v_r [m/s]: R at rest when 0, with ω_r.
        omega_r: ω_r [rad/s].
        tolerance: The tolerances.

    Returns:
        A bool, or a bool array of the broadcast shape.
    """
    e1, e2, e3 = tracking_error(np.asarray(x, dtype=float), np.asarray(y, dtype=float),
                                np.asarray(phi, dtype=float), np.asarray(x_r, dtype=float),
                                np.asarray(y_r, dtype=float), np.asarray(phi_r, dtype=float),
                                NUMPY)
    return ((np.asarray(v_r) == 0.0) & (np.asarray(omega_r) == 0.0)
            & (np.hypot(e1, e2) <= tolerance.xy) & (np.abs(e3) <= tolerance.yaw)
            & (np.abs(v) <= tolerance.stopped) & (np.abs(omega) <= tolerance.stopped))
