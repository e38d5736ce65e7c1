# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch plant's lane loop, compiled with numba when it is installed (optional).

``hold_lanes`` runs ``integrator.rk4_hold`` (the same source, compiled; not a second copy of
the math) for each variant in turn; with the same expressions in the same order and no
fast-math its results equal the Python float path of a single run to the last bit.
``batch_hold`` compiles it on first use, or returns None when numba is not installed, fails
to import, or is disabled (``NUMBA_DISABLE_JIT``, ``TWMR_NUMBA=0``); the batch engine then
keeps its numpy plant. The machine code is cached (``cache=True``) in ``__pycache__``, or
where numba's cache locators put it (``NUMBA_CACHE_DIR``), else compiled once per process.
"""
from __future__ import annotations

import hashlib
import importlib.util
import math
import os
from pathlib import Path
import types
from typing import Any, Callable, Optional
import warnings

import numpy as np

from twmr_sim.plant import integrator
from twmr_sim.plant.dynamics import PlantCoefficients
from twmr_sim.plant.integrator import CodedDisturbance

# The compiled integrator.rk4_hold; hold_lanes' numba global, set before hold_lanes compiles.
_rk4_hold: Any = None
_kernel: Optional[Callable[..., None]] = None
_loaded = False


def hold_lanes(state: np.ndarray, tau_r: np.ndarray, tau_l: np.ndarray,
               coefficients: PlantCoefficients, disturbance: CodedDisturbance, t0: float,
               step: float, substeps: int) -> None:
    """Run ``integrator.rk4_hold`` for every variant j, in place on ``state[:, j]``.

    Args:
        state: (7, N) float64, rows as ``dynamics.State``; overwritten with the result.
        tau_r: (N,) held right wheel torques [N·m].
        tau_l: (N,) held left wheel torques [N·m].
        coefficients: the variants' ``PlantCoefficients``: ``A``, ``C``, ``F`` as (4, N)
            arrays (row-major entries as rows), ``b`` and ``r`` as (N,) arrays [m].
        disturbance: the variants' disturbance of one kind: ``offset``, ``amplitude``,
            ``step`` as (2, N) arrays, the other numbers as (N,) arrays.
        t0: time at the start of the hold [s].
        step: RK4 step [s].
        substeps: number of RK4 steps.
    """
    a, c, f = coefficients.A, coefficients.C, coefficients.F
    b, r = coefficients.b, coefficients.r
    offset, amplitude, step_change = disturbance.offset, disturbance.amplitude, disturbance.step
    frequency_hz, phase_rad = disturbance.frequency_hz, disturbance.phase_rad
    step_time_s = disturbance.step_time_s
    for j in range(state.shape[1]):
        lane_coefficients = PlantCoefficients(
            (a[0, j], a[1, j], a[2, j], a[3, j]), (c[0, j], c[1, j], c[2, j], c[3, j]),
            (f[0, j], f[1, j], f[2, j], f[3, j]), b[j], r[j])
        lane_disturbance = CodedDisturbance(
            disturbance.code, (offset[0, j], offset[1, j]), (amplitude[0, j], amplitude[1, j]),
            frequency_hz[j], phase_rad[j], (step_change[0, j], step_change[1, j]),
            step_time_s[j])
        end = _rk4_hold(
            math.cos, math.sin,
            (state[0, j], state[1, j], state[2, j], state[3, j], state[4, j], state[5, j],
             state[6, j]),
            tau_r[j], tau_l[j], lane_coefficients, lane_disturbance, t0, step, substeps)
        for k in range(7):
            state[k, j] = end[k]


def batch_hold() -> Optional[Callable[..., None]]:
    """Return ``hold_lanes`` compiled, or None when numba is unavailable or disabled.

    Compiled (or loaded from numba's cache) once per process, on the first call.

    Returns:
        The compiled ``hold_lanes``, or None.
    """
    global _kernel, _loaded
    if not _loaded:
        _loaded = True
        _kernel = _compile()
    return _kernel


def _compile() -> Optional[Callable[..., None]]:
    """Compile ``hold_lanes``, its cache entry named after integrator.py's content.

    Returns:
        The compiled function, or None when numba is unavailable or disabled.
    """
    global _rk4_hold
    if os.environ.get('TWMR_NUMBA', '1').strip() == '0':
        return None
    if importlib.util.find_spec('numba') is None:
        return None
    try:
        import numba
    except (ImportError, OSError) as exc:  # installed, but e.g. built for another numpy
        warnings.warn(f'twmr_sim.batch.kernels: numba is installed but does not import ({exc}); '
                      'the batch engine uses its numpy plant', RuntimeWarning, stacklevel=3)
        return None
    if numba.config.DISABLE_JIT:
        return None
    # not cached itself: hold_lanes' cache entry holds its machine code
    _rk4_hold = numba.njit(cache=False)(integrator.rk4_hold)
    # numba's cache is invalidated by edits of the file that defines a function, not of the
    # files of functions it calls (numba docs, "Cache invalidation"); hold_lanes inlines
    # integrator.rk4_hold, so its cache entry is named after integrator.py's content as well.
    digest = _source_digest(integrator.__file__)
    if digest is None:
        return numba.njit(cache=False)(hold_lanes)
    lanes = types.FunctionType(hold_lanes.__code__, hold_lanes.__globals__, 'hold_lanes')
    lanes.__qualname__ = f'hold_lanes_{digest}'   # numba names cache files by qualname
    return _jit(numba, lanes)


def _jit(numba: Any, function: Callable[..., Any]) -> Any:
    """Return ``numba.njit(cache=True)(function)``, uncached when there is nowhere to cache.

    Args:
        numba: the numba module.
        function: the function to compile.

    Returns:
        The compiled dispatcher.
    """
    try:
        return numba.njit(cache=True)(function)
    except RuntimeError:  # "cannot cache function ...: no locator available for file ..."
        # one message for every function, so that Python shows it once per process
        warnings.warn(f'twmr_sim.batch.kernels: numba finds no writable cache folder for '
                      f'{Path(integrator.__file__).parent}; the batch plant is compiled anew in '
                      'every process (a few seconds). Set NUMBA_CACHE_DIR to a writable '
                      'folder to keep it.', RuntimeWarning)
        return numba.njit(cache=False)(function)


def _source_digest(path: Optional[str]) -> Optional[str]:
    """Return a short hash of the file at ``path``.

    Args:
        path: the file.

    Returns:
        16 hex digits of its sha256, or None when it cannot be read.
    """
    try:
        return hashlib.sha256(Path(str(path)).read_bytes()).hexdigest()[:16]
    except OSError:
        return None
