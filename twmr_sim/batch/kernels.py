# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch engine's compiled code, by numba when it is installed (optional).

``chunk_kernel`` compiles ``lanes.simulate_lanes``, the whole loop of a chunk (controller,
failure check, online metrics, plant), or ``fault_lanes.simulate_faulty_lanes`` (the same
with the odometry channel and the command watchdog), with their names bound to compiled
copies of the single run's own functions: ``control_step`` (with ``kinematic_law``,
``tracking_error``, ``tracking_error_rate``, ``wrap_angle``), ``integrator.rk4_hold``,
``fold_sample``, ``simulator.brake_torque``, ``ScalarMath``'s ``sign``, ``clip`` and
``where``. Compiled
copies of the same source, with the same expressions in the same order and no fast-math,
give the single run's results to the last bit: libm's ``cos``, ``sin``, ``tanh`` are what
Python's ``math`` calls. ``control_step`` branches on the names of the law and the switching
function; its copy compares integer codes instead (``STRUCTURE_CODES``), which is what lets
it run in ~35 ns instead of ~95 ns with strings.

``hold_lanes`` runs ``integrator.rk4_hold`` alone for each variant in turn (the plant of
``twmr_sim.batch.plant``). ``batch_hold`` and ``chunk_kernel`` compile on first use, or
return None when numba is not installed, fails to import, or is disabled
(``NUMBA_DISABLE_JIT``, ``TWMR_NUMBA=0``); the batch engine then keeps its numpy path. The
machine code is cached (``cache=True``) in ``__pycache__``, or where numba's cache locators
put it (``NUMBA_CACHE_DIR``), else compiled once per process.
"""
from __future__ import annotations

import hashlib
import importlib.util
import math
import os
from pathlib import Path
import types
from typing import Any, Callable, Dict, Optional, Sequence, Tuple
import warnings

import numpy as np

from twmr_control.core import array_math, controller, tracking
from twmr_control.core.array_math import ScalarMath
from twmr_sim.batch import fault_lanes, lanes, online_metrics
from twmr_sim.batch.lanes import LaneCoefficients, LaneDisturbance
from twmr_sim.offline import metrics
from twmr_sim.plant import integrator, simulator
from twmr_sim.plant.dynamics import PlantCoefficients
from twmr_sim.plant.integrator import CodedDisturbance

__all__ = ['batch_hold', 'chunk_kernel', 'hold_lanes', 'LaneCoefficients', 'LaneDisturbance',
           'STRUCTURE_CODES']

# The law and switching names ``control_step`` compares with, and their codes in the
# compiled copy (law names and switching names are distinct).
STRUCTURE_CODES: Dict[str, int] = {
    **{name: code for code, name in enumerate(controller.LAWS)},
    **{name: code for code, name in enumerate(controller.SWITCHING)}}
# Every module whose code or constants the chunk kernels hold, with this one (how they are
# compiled): their cache entries are named after these files' content (numba only notices
# edits of the file that defines the cached function).
KERNEL_SOURCES = (integrator, simulator, controller, tracking, array_math, online_metrics,
                  metrics, lanes, fault_lanes)

# The compiled integrator.rk4_hold; hold_lanes' numba global, set before hold_lanes compiles.
_rk4_hold: Any = None
_kernel: Optional[Callable[..., None]] = None
_loaded = False
# chunk_kernel's dispatchers, by (parallel, faults)
_chunk_kernels: Dict[Tuple[bool, bool], Optional[Callable[..., None]]] = {}


def hold_lanes(state: np.ndarray, tau_r: np.ndarray, tau_l: np.ndarray,
               coefficients: LaneCoefficients, disturbance: LaneDisturbance, t0: float,
               step: float, substeps: int) -> None:
    """Run ``integrator.rk4_hold`` for every variant j, in place on ``state[:, j]``.

    Args:
        state: (7, N) float64, rows as ``dynamics.State``; overwritten with the result.
        tau_r: (N,) held right wheel torques [N·m].
        tau_l: (N,) held left wheel torques [N·m].
        coefficients: the variants' plant coefficients.
        disturbance: the variants' disturbance of one kind.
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
    # numba.config defines its options at import time through globals() (_EnvReloader), so
    # numba's own typing does not declare them
    if numba.config.DISABLE_JIT:  # type: ignore[attr-defined]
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


def _jit(numba: Any, function: Callable[..., Any], parallel: bool = False
         ) -> Callable[..., Any]:
    """Return ``numba.njit(cache=True)(function)``, uncached when there is nowhere to cache.

    Compiled with ``nogil=True``: threads of one process (a Dask worker's) run kernels at
    the same time.

    Args:
        numba: the numba module.
        function: the function to compile.
        parallel: compile its ``prange`` loops for numba's threads.

    Returns:
        The compiled dispatcher.
    """
    try:
        compiled: Callable[..., Any] = numba.njit(cache=True, parallel=parallel,
                                                  nogil=True)(function)
    except RuntimeError:  # "cannot cache function ...: no locator available for file ..."
        # one message for every function, so that Python shows it once per process
        warnings.warn(f'twmr_sim.batch.kernels: numba finds no writable cache folder for '
                      f'{Path(integrator.__file__).parent}; the batch plant is compiled anew in '
                      'every process (a few seconds). Set NUMBA_CACHE_DIR to a writable '
                      'folder to keep it.', RuntimeWarning)
        compiled = numba.njit(cache=False, parallel=parallel, nogil=True)(function)
    return compiled


def chunk_kernel(parallel: bool = False, faults: bool = False
                 ) -> Optional[Callable[..., None]]:
    """Return the chunk kernel compiled, or None when numba is unavailable or disabled.

    Compiled (or loaded from numba's cache, ~0.1 s) once per process and kind, on the first
    call; the first compile takes 3-15 s (serial, nominal: the least).

    Args:
        parallel: spread the variants over numba's threads (``prange``); else one thread.
        faults: ``fault_lanes.simulate_faulty_lanes`` (variants with odometry faults); else
            ``lanes.simulate_lanes``.

    Returns:
        The compiled kernel, or None (when ``batch_hold`` is None).
    """
    if batch_hold() is None:
        return None
    if (parallel, faults) not in _chunk_kernels:
        import numba
        _chunk_kernels[parallel, faults] = _compile_chunk(numba, parallel, faults)
    return _chunk_kernels[parallel, faults]


def _function(function: Callable[..., Any], **names: Any) -> Any:
    """Return a copy of ``function`` that sees ``names`` in place of its module's globals.

    Defaults are dropped: the compiled callers pass every argument.
    """
    code = function.__code__
    return types.FunctionType(code, {**function.__globals__, **names}, code.co_name)


def _recompiled(numba: Any, function: Callable[..., Any],
                names: Optional[Dict[str, Any]] = None, inline: str = 'always') -> Any:
    """Return ``function`` compiled by numba, with ``names`` bound as in ``_function``.

    Inlined into its callers by default (``inline='always'``): numba compiles every function
    into a module of its own, and the calls between them cost ~10 % of the kernel's time.
    """
    return numba.njit(cache=False, inline=inline)(_function(function, **(names or {})))


def _coded_names() -> Dict[str, int]:
    """Return controller's constants that name a law or switching function, as codes.

    Raises:
        RuntimeError: ``control_step`` compares with such a name as a literal, which its
            compiled copy could not replace by a code.
    """
    code = controller.control_step.__code__
    literals = sorted(value for value in code.co_consts
                      if isinstance(value, str) and value in STRUCTURE_CODES)
    if literals:
        raise RuntimeError('twmr_sim.batch.kernels: control_step compares with the literal(s) '
                           f'{", ".join(literals)}; expected the module constants (ISMC, SIGN, '
                           '...) that the compiled copy replaces by codes')
    found = {name: getattr(controller, name, None) for name in code.co_names}
    return {name: STRUCTURE_CODES[value] for name, value in found.items()
            if isinstance(value, str) and value in STRUCTURE_CODES}


def _compile_chunk(numba: Any, parallel: bool, faults: bool) -> Callable[..., None]:
    """Compile a chunk kernel's source with the single run's functions compiled into it.

    Args:
        numba: the numba module.
        parallel: ``lane_range`` is ``numba.prange`` (else ``range``).
        faults: compile ``fault_lanes.simulate_faulty_lanes``, else ``lanes.simulate_lanes``.

    Returns:
        The dispatcher; cached under a name carrying a digest of ``KERNEL_SOURCES``.
    """
    lane_math = types.ModuleType('twmr_sim.batch.kernels.lane_math')
    # libm's functions, as Python's math; fmod from numpy (numba has no math.fmod): fmod is
    # exact, so every correct implementation gives the same bits
    for name, value in (('cos', math.cos), ('sin', math.sin), ('tanh', math.tanh),
                        ('fabs', math.fabs), ('hypot', math.hypot), ('fmod', np.fmod)):
        setattr(lane_math, name, value)
    for name in ('sign', 'clip', 'where'):   # SCALAR's own, compiled
        setattr(lane_math, name, _recompiled(numba, getattr(ScalarMath, name)))
    wrap_angle = _recompiled(numba, array_math.wrap_angle)
    error = _recompiled(numba, tracking.tracking_error, {'wrap_angle': wrap_angle})
    # not inlined: compiled on its own, numba prunes the reference_accel branch for the
    # None the kernels pass (inlined, it types the branch and cannot unpack None)
    law = _recompiled(numba, controller.kinematic_law, {
        'tracking_error': error,
        'tracking_error_rate': _recompiled(numba, tracking.tracking_error_rate)},
        inline='never')
    step = _recompiled(numba, controller.control_step, {'kinematic_law': law,
                                                        **_coded_names()})
    names = dict(
        control_step=step, rk4_hold=_recompiled(numba, integrator.rk4_hold),
        fold_sample=_recompiled(numba, online_metrics.fold_sample,
                                {'_settle': _recompiled(numba, online_metrics._settle)}),
        first_non_finite=_recompiled(numba, lanes.first_non_finite),
        # once per variant and call; inlined, they trip the parallel compiler's array analysis
        lane_controller=_recompiled(numba, lanes.lane_controller, inline='never'),
        lane_plant=_recompiled(numba, lanes.lane_plant, inline='never'),
        tracking_error=error, brake_torque=_recompiled(numba, simulator.brake_torque),
        LANE_MATH=lane_math, lane_range=numba.prange if parallel else range)
    # one variant per call, everything it calls inlined; not inlined itself into the loop
    # over the variants, which numba's parallel compiler then handles
    source: Callable[..., None]
    if faults:
        source = fault_lanes.simulate_faulty_lanes
        names['simulate_faulty_lane'] = _recompiled(numba, fault_lanes.simulate_faulty_lane,
                                                    names, inline='never')
    else:
        source = lanes.simulate_lanes
        names['simulate_lane'] = _recompiled(numba, lanes.simulate_lane, names,
                                             inline='never')
    kernel = _function(source, **names)
    digest = kernel_digest()
    if digest is None:
        compiled: Callable[..., None] = numba.njit(cache=False, parallel=parallel,
                                                   nogil=True)(kernel)
        return compiled
    kernel.__qualname__ = f'{source.__name__}_{"parallel" if parallel else "serial"}_{digest}'
    return _jit(numba, kernel, parallel)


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


def kernel_digest() -> Optional[str]:
    """Return the digest the chunk kernels' cache entries are named after.

    Returns:
        ``_sources_digest`` of ``KERNEL_SOURCES`` and this file, or None.
    """
    return _sources_digest([module.__file__ for module in KERNEL_SOURCES] + [__file__])


def _sources_digest(paths: Sequence[Optional[str]]) -> Optional[str]:
    """Return a short hash of the files at ``paths``, together.

    Args:
        paths: the files.

    Returns:
        16 hex digits of the sha256 of their contents in order, or None when one cannot be
        read.
    """
    digest = hashlib.sha256()
    for path in paths:
        try:
            digest.update(Path(str(path)).read_bytes())
        except OSError:
            return None
    return digest.hexdigest()[:16]
