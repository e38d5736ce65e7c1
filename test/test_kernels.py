# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The plant math ``integrator.rk4_hold`` in its three uses, held together.

Python floats (the single run) against numba's compiled lane loop (``twmr_sim.batch.kernels``,
bit for bit) and against numpy arrays (``integrate_hold(..., xp=NUMPY)``, to 1e-12), for
every disturbance kind, with and without wheel friction; its disturbance against
``Disturbance.at`` through a textbook RK4; and the kernel's loading rules (numba missing or
disabled, no writable cache folder).
"""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from twmr_control.core.array_math import NUMPY, SCALAR
from twmr_control.core.robot import RobotParameters
from twmr_sim.batch import kernels
from twmr_sim.batch.plant import plant_hold
from twmr_sim.plant import integrator
from twmr_sim.plant.disturbance import Disturbance, KINDS
from twmr_sim.plant.dynamics import PlantCoefficients, state_derivative
from twmr_sim.plant.integrator import integrate_hold

LANES = 12
HOLDS = 6          # control periods of 10 RK4 steps of 1 ms
STEP, SUBSTEPS = 1e-3, 10
TABLE_1 = dict(b=0.39, r=0.16, d=0.45, l=1.2, m_c=32.67, m_w=2.75, I_c=17.85, I_w=0.0135,
               I_m=0.0068)


def random_lanes(kind: str, friction: float, seed: int = 5):
    """Per-lane states, torques, plants and disturbances of ``kind``.

    Magnitudes are those of the paper's robot; step times fall inside the simulated window so
    the step switches on.
    """
    rng = np.random.default_rng(seed)
    t0 = 37.0
    states = np.stack([rng.uniform(-2.0, 2.0, LANES), rng.uniform(-2.0, 2.0, LANES),
                       rng.uniform(-4.0, 4.0, LANES), rng.uniform(-0.4, 0.4, LANES),
                       rng.uniform(-1.0, 1.0, LANES), rng.uniform(-9.0, 9.0, LANES),
                       rng.uniform(-9.0, 9.0, LANES)])
    torques = rng.uniform(-40.0, 40.0, (HOLDS, 2, LANES))
    def draw(low, high, size=None):  # Python floats, as a parsed scenario holds them
        drawn = rng.uniform(low, high, size)
        return tuple(drawn.tolist()) if size else float(drawn)

    plants = [PlantCoefficients.from_robot(
        RobotParameters(**{**TABLE_1, 'm_c': draw(28.0, 38.0), 'I_c': draw(15.0, 21.0),
                           'd': draw(0.3, 0.6)}),
        friction * draw(0.5, 1.5)) for _ in range(LANES)]
    disturbances = [Disturbance(
        kind=kind, offset=draw(-0.5, 0.5, 2), amplitude=draw(0.0, 0.8, 2),
        frequency_hz=draw(0.05, 3.0), phase_rad=draw(0.0, 2.0 * math.pi),
        step=draw(-1.0, 1.0, 2), step_time_s=t0 + draw(0.0, HOLDS * SUBSTEPS * STEP))
        for _ in range(LANES)]
    return t0, states, torques, plants, disturbances


def float_path(t0, states, torques, plants, disturbances):
    """Each lane alone through ``integrate_hold`` on Python floats, as ``Plant.advance``."""
    ends = []
    for lane in range(LANES):
        state = tuple(float(value) for value in states[:, lane])
        for hold in range(HOLDS):
            state = integrate_hold(state, float(torques[hold, 0, lane]),
                                   float(torques[hold, 1, lane]), t0 + hold * SUBSTEPS * STEP,
                                   STEP, SUBSTEPS, plants[lane], disturbances[lane])
        ends.append(state)
    return np.array(ends).T


def stacked(plants, disturbances):
    """The lanes' coefficients and disturbances with one (LANES,) array per number."""
    def column(values):
        return np.array(values, dtype=float)

    coefficients = PlantCoefficients(
        *(tuple(column(entries) for entries in zip(*(p[i] for p in plants))) for i in range(3)),
        column([p.b for p in plants]), column([p.r for p in plants]))
    first = disturbances[0]
    disturbance = Disturbance(
        kind=first.kind,
        offset=tuple(column(pair) for pair in zip(*(d.offset for d in disturbances))),
        amplitude=tuple(column(pair) for pair in zip(*(d.amplitude for d in disturbances))),
        frequency_hz=column([d.frequency_hz for d in disturbances]),
        phase_rad=column([d.phase_rad for d in disturbances]),
        step=tuple(column(pair) for pair in zip(*(d.step for d in disturbances))),
        step_time_s=column([d.step_time_s for d in disturbances]))
    return coefficients, disturbance


@pytest.fixture(scope='module')
def compiled():
    pytest.importorskip('numba')
    kernel = kernels.batch_hold()
    if kernel is None:
        pytest.skip('the compiled kernel is disabled here (TWMR_NUMBA=0 or NUMBA_DISABLE_JIT)')
    return kernel


@pytest.mark.parametrize('friction', [0.0, 0.6])
@pytest.mark.parametrize('kind', KINDS)
def test_compiled_lanes_equal_the_float_path_bit_for_bit(compiled, kind, friction):
    t0, states, torques, plants, disturbances = random_lanes(kind, friction)
    expected = float_path(t0, states, torques, plants, disturbances)
    coefficients, disturbance = stacked(plants, disturbances)
    advance = plant_hold(coefficients, disturbance, STEP, SUBSTEPS)
    state = states.copy()
    for hold in range(HOLDS):
        advance(state, torques[hold, 0], torques[hold, 1], t0 + hold * SUBSTEPS * STEP)
    assert np.array_equal(state, expected), np.abs(state - expected).max()
    assert np.all(np.isfinite(state)) and not np.array_equal(state, states)


@pytest.mark.parametrize('friction', [0.0, 0.6])
@pytest.mark.parametrize('kind', KINDS)
def test_numpy_path_matches_the_float_path(kind, friction):
    t0, states, torques, plants, disturbances = random_lanes(kind, friction, seed=8)
    expected = float_path(t0, states, torques, plants, disturbances)
    coefficients, disturbance = stacked(plants, disturbances)
    state = tuple(states)
    for hold in range(HOLDS):
        state = integrate_hold(state, torques[hold, 0], torques[hold, 1],
                               t0 + hold * SUBSTEPS * STEP, STEP, SUBSTEPS, coefficients,
                               disturbance, NUMPY)
    np.testing.assert_allclose(np.array(state), expected, rtol=1e-12, atol=1e-12)


def textbook_rk4(state, tau_r, tau_l, t0, step, substeps, c, disturbance):
    """RK4 on ``dynamics.state_derivative`` with f(t) from ``Disturbance.at``."""
    a = c.A
    base_v, base_w = a[0] * tau_r + a[1] * tau_l, a[2] * tau_r + a[3] * tau_l

    def rate(t, s):
        f1, f2 = disturbance.at(t, SCALAR)
        return state_derivative(s, base_v - f1, base_w - f2, c, SCALAR)

    for i in range(substeps):
        t = t0 + i * step
        k1 = rate(t, state)
        k2 = rate(t + 0.5 * step, tuple(s + 0.5 * step * k for s, k in zip(state, k1)))
        k3 = rate(t + 0.5 * step, tuple(s + 0.5 * step * k for s, k in zip(state, k2)))
        k4 = rate(t + step, tuple(s + step * k for s, k in zip(state, k3)))
        state = tuple(s + step / 6.0 * (p + 2.0 * q + 2.0 * r + w)
                      for s, p, q, r, w in zip(state, k1, k2, k3, k4))
    return state


@pytest.mark.parametrize('kind', KINDS)
def test_rk4_hold_disturbance_is_disturbance_at(kind):
    """rk4_hold's f(t) is Disturbance.at at the RK4 stage times.

    rk4_hold evaluates f(t) its own way (a rotated sinusoid, integer kind codes); the check
    runs over a hold long enough to see it.
    """
    t0, states, _, plants, disturbances = random_lanes(kind, 0.3, seed=13)
    for lane in range(3):
        state = tuple(float(value) for value in states[:, lane])
        disturbance = disturbances[lane]._replace(step_time_s=t0 + 0.1234)
        fast = integrate_hold(state, 12.0, -7.0, t0, STEP, 400, plants[lane], disturbance)
        reference = textbook_rk4(state, 12.0, -7.0, t0, STEP, 400, plants[lane], disturbance)
        np.testing.assert_allclose(fast, reference, rtol=1e-12, atol=1e-12)


def test_disturbance_codes_cover_every_kind():
    assert sorted(integrator.DISTURBANCE_CODES) == sorted(KINDS)
    assert len(set(integrator.DISTURBANCE_CODES.values())) == len(KINDS)


# --- loading -----------------------------------------------------------------------------

@pytest.fixture
def fresh_loader(monkeypatch):
    """``kernels.batch_hold`` as in a new process (restored afterwards)."""
    monkeypatch.setattr(kernels, '_loaded', False)
    monkeypatch.setattr(kernels, '_kernel', None)
    monkeypatch.setattr(kernels, '_rk4_hold', kernels._rk4_hold)


def test_without_numba_the_batch_keeps_the_numpy_plant(fresh_loader, monkeypatch):
    monkeypatch.setitem(sys.modules, 'numba', None)   # as if not installed
    assert kernels.batch_hold() is None


def test_twmr_numba_0_disables_the_kernel(fresh_loader, monkeypatch):
    monkeypatch.setenv('TWMR_NUMBA', '0')
    assert kernels.batch_hold() is None


def test_cache_is_named_after_plant_source(compiled):
    """The lane loop's cache entry's name carries a digest of integrator.py.

    Numba does not see edits of integrator.py in the lane loop's cache (kernels.py docstring).
    """
    digest = kernels._source_digest(integrator.__file__)
    assert digest and compiled.py_func.__qualname__ == f'hold_lanes_{digest}'
    assert kernels._source_digest('/nonexistent/plant.py') is None


def square(value):
    return value * value


def test_no_writable_cache_folder_compiles_without_cache(monkeypatch):
    numba = pytest.importorskip('numba')
    from numba.core import caching
    monkeypatch.setattr(caching.CacheImpl, '_locator_classes', [])   # nowhere to write
    monkeypatch.setattr(numba.config, 'CACHE_LOCATOR_CLASSES', '', raising=False)
    with pytest.warns(RuntimeWarning, match='no writable cache folder.*NUMBA_CACHE_DIR'):
        compiled_square = kernels._jit(numba, square)
    assert compiled_square(3.0) == 9.0
