# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Whole offline runs on the new trajectories, against the issue's physics thresholds.

The figure-eight benchmark (lemniscate of Gerono 4 m × 2 m on its own time law, peak speed
0.5 and 1 m/s, ISMC with sat): error RMS after 10 s ≤ 0.001 mm and ≤ 0.01 mm with the
reference's accelerations in ż_d, about a hundred times more without. The paper's path with
smoothed joints and a 0.05 m/s² profile: the largest |S| after the start transient and the
largest torque step at least 10× smaller than on the raw segments.
"""
from __future__ import annotations

import numpy as np
import pytest

from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario


def error_rms_mm(scenario: str, feedforward: bool) -> float:
    run = run_offline(Scenario.load(scenario=scenario, overrides=[
        f'controller_node.accel_feedforward={str(feedforward).lower()}']))
    return run.metrics()['error_rms_mm']


@pytest.mark.parametrize('scenario, bound_mm', [('figure_eight_0p5', 0.001),
                                                ('figure_eight_1p0', 0.01)])
def test_figure_eight_accuracy_with_and_without_the_accelerations(scenario, bound_mm):
    with_terms = error_rms_mm(scenario, True)
    without = error_rms_mm(scenario, False)
    assert with_terms <= bound_mm
    assert without >= 50.0 * with_terms   # the feedforward is worth two orders of magnitude


def after_transient(scenario: str):
    run = run_offline(Scenario.load(scenario=scenario))
    steady = run.column('t') > 10.0
    surface = np.maximum(np.abs(run.column('s1')), np.abs(run.column('s2')))[steady].max()
    steps = np.maximum(np.abs(np.diff(run.column('tau_r'))),
                       np.abs(np.diff(run.column('tau_l'))))[steady[1:]].max()
    return surface, steps


def test_smoothed_joints_shrink_the_sliding_surface_and_the_torque_steps():
    raw_surface, raw_steps = after_transient('smooth')   # the raw segments, sat switching
    surface, steps = after_transient('paper_smooth_joints')
    assert surface * 10.0 <= raw_surface
    assert steps * 10.0 <= raw_steps
