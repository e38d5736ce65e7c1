# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The PNG figures of ``twmr report``: the paper's Fig. 4-8, the wheel torques and S."""
from __future__ import annotations

from pathlib import Path
from typing import Any, List, Tuple

import numpy as np

from twmr_sim.analysis.run_data import RunData

PAPER_START_S = 6.0  # Fig. 4 and Fig. 6 show the first seconds


def draw_figures(data: RunData, folder: Path) -> List[Tuple[str, str]]:
    """Draw the paper's figures (Fig. 4-8), the wheel torques and S of a run as PNG files.

    Args:
        data: The run.
        folder: Where the files go.

    Returns:
        ``[(file name, caption), …]`` of the figures drawn.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    c = data.column
    t = c('t')
    start = t <= t[0] + PAPER_START_S
    figures: List[Tuple[str, str]] = []

    def save(fig: Any, name: str, caption: str) -> None:
        fig.tight_layout()
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        figures.append((name, caption))

    for name, mask, caption in (
            ('fig4_trajectory_start.png', start,
             f'Fig. 4: movement at the beginning (first {PAPER_START_S:g} s)'),
            ('fig5_trajectory.png', slice(None), 'Fig. 5: movement over the full run')):
        fig, ax = plt.subplots(figsize=(6.4, 5.6))
        ax.plot(c('x_r')[mask], c('y_r')[mask], color='tab:blue', label='reference R')
        ax.plot(c('x')[mask], c('y')[mask], color='tab:red', label='robot M', lw=1.2)
        ax.plot(c('x')[0], c('y')[0], 'o', color='tab:red', ms=4)
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(caption.split(': ', 1)[1])
        save(fig, name, caption)

    for name, mask, caption in (
            ('fig6_errors_start.png', start,
             f'Fig. 6: tracking errors over the first {PAPER_START_S:g} s'),
            ('fig7_errors.png', slice(None), 'Fig. 7: tracking errors over the full run')):
        fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7.2, 5.2))
        top.plot(t[mask], 1e3 * c('e1')[mask], label='e1 (along track)')
        top.plot(t[mask], 1e3 * c('e2')[mask], label='e2 (cross track)')
        top.set_ylabel('position error [mm]')
        top.legend()
        bottom.plot(t[mask], np.degrees(c('e3')[mask]), color='tab:green', label='e3')
        bottom.set_ylabel('heading error [deg]')
        bottom.set_xlabel('t [s]')
        bottom.legend()
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
        top.set_title(caption.split(': ', 1)[1])
        save(fig, name, caption)

    fig, ax = plt.subplots(figsize=(7.2, 3.6))
    ax.plot(t, 1e3 * c('v'), color='tab:red', lw=0.8, label='v')
    ax.plot(t, 1e3 * c('v_r'), color='tab:blue', lw=1.0, label='v_r')
    steady = t > 10.0
    if steady.any():
        # the robot's steady range and the whole reference (a profile from or to rest)
        low, high = np.percentile(1e3 * c('v')[steady], [0.5, 99.5])
        pad = max(2.0, 0.2 * (high - low))
        low, high = min(low, 1e3 * c('v_r').min()), max(high, 1e3 * c('v_r').max())
        ax.set_ylim(low - pad, high + pad)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('linear velocity [mm/s]')
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title('linear velocity of M (y range: after 10 s; start-up peak clipped)')
    save(fig, 'fig8_velocity.png', 'Fig. 8: linear velocity over the full run')

    fig, (full, zoom) = plt.subplots(2, 1, figsize=(7.2, 5.2))
    for ax, mask in ((full, slice(None)), (zoom, start)):
        ax.plot(t[mask], c('tau_r')[mask], lw=0.7, label='τ right')
        ax.plot(t[mask], c('tau_l')[mask], lw=0.7, label='τ left')
        ax.set_ylabel('wheel torque [N·m]')
        ax.grid(alpha=0.3)
        ax.legend()
    full.set_title('commanded wheel torques: full run (top), first seconds (bottom)')
    zoom.set_xlabel('t [s]')
    save(fig, 'wheel_torques.png', 'Wheel torques')

    if data.has_surfaces:
        fig, ax = plt.subplots(figsize=(7.2, 3.6))
        ax.plot(t, c('s1'), lw=0.7, label='S1 (linear) [m/s]')
        ax.plot(t, c('s2'), lw=0.7, label='S2 (angular) [rad/s]')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('sliding surface S')
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title('integral sliding surfaces (Eq. 21)')
        save(fig, 'sliding_surfaces.png', 'Sliding surfaces S (Eq. 21)')
    return figures
