# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Odometry against the truth in a recorded run: how far ``odom`` drifted from ``ground_truth``.

On the MuJoCo plant ``odom`` is the driver's dead reckoning from the wheel encoders, so a
wheel that slips shows as a growing distance between the two poses of M; on the model plant
the two are one (unless odometry faults were simulated). The samples are paired by stamp.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Dict, Optional, Tuple

import numpy as np

from twmr_sim.analysis.run_data import odometry_values, Values
from twmr_sim.bag.reader import BagReader

TRUTH = 'ground_truth'


@dataclass(frozen=True)
class OdometryDrift:
    """odom − ground_truth at the stamps both carry.

    Attributes:
        t: Stamps [s].
        position_m: Distance between the two positions of M [m].
        heading_rad: φ_odom − φ_true, wrapped to (−π, π] [rad].
    """

    t: np.ndarray
    position_m: np.ndarray
    heading_rad: np.ndarray

    def metrics(self) -> Dict[str, float]:
        """The largest and the last difference, as ``Plant.odometry_drift`` gives them."""
        return {'position_max_mm': 1e3 * float(self.position_m.max()),
                'position_final_mm': 1e3 * float(self.position_m[-1]),
                'heading_max_deg': math.degrees(float(np.abs(self.heading_rad).max())),
                'heading_final_deg': math.degrees(float(self.heading_rad[-1]))}


def read_odometry_drift(source: Path, truth_topic: str) -> Optional[OdometryDrift]:
    """The drift of a bag's ``odom`` from its ``ground_truth``.

    Args:
        source: The bag.
        truth_topic: The bag's name of ``ground_truth`` (``RunData.truth_topic``); the
            odometry is ``odom`` beside it.

    Returns:
        The drift, or None when the bag lacks either topic, they share fewer than two
        stamps, or they never differ.
    """
    if not truth_topic.endswith(TRUTH):
        return None
    reader = BagReader(source)
    odom = reader.resolve_topic(truth_topic[:-len(TRUTH)] + 'odom')
    if odom is None:
        return None
    poses: Dict[str, Dict[int, Values]] = {truth_topic: {}, odom: {}}
    for message, msg in reader.deserialized([truth_topic, odom]):
        t_ns, values = odometry_values(msg)
        poses[message.topic][t_ns] = values
    stamps = sorted(set(poses[truth_topic]) & set(poses[odom]))
    if len(stamps) < 2:
        return None
    truth = np.array([poses[truth_topic][t_ns][:3] for t_ns in stamps])
    measured = np.array([poses[odom][t_ns][:3] for t_ns in stamps])
    difference = measured - truth
    if not difference.any():
        return None
    heading = np.remainder(difference[:, 2] + math.pi, 2.0 * math.pi) - math.pi
    return OdometryDrift(np.array(stamps, dtype=float) * 1e-9,
                         np.hypot(difference[:, 0], difference[:, 1]), heading)


def draw_odometry_drift(drift: OdometryDrift, folder: Path) -> Tuple[str, str]:
    """Plot the drift (distance [mm] and heading [deg] over t) as ``odometry_drift.png``.

    Returns:
        ``(file name, caption)``.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    name, caption = 'odometry_drift.png', 'Odometry drift: odom − ground_truth'
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7.2, 5.2))
    top.plot(drift.t, 1e3 * drift.position_m, color='tab:purple')
    top.set_ylabel('|p_odom − p_true| [mm]')
    top.set_title('wheel odometry (dead reckoning) against the true pose of M')
    bottom.plot(drift.t, np.degrees(drift.heading_rad), color='tab:green')
    bottom.set_ylabel('φ_odom − φ_true [deg]')
    bottom.set_xlabel('t [s]')
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / name, dpi=110)
    plt.close(fig)
    return name, caption
