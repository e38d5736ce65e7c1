# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Fixed-step RK4 of the plant under a zero-order-held torque: the one integrator.

The offline runner and the plant node advance the plant through ``integrate_hold`` (via
``Plant``), the batch engine through the same ``rk4_hold`` on numpy arrays or compiled by
numba (``twmr_sim.batch.kernels``).
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple, Tuple

from twmr_control.core.array_math import SCALAR
from twmr_sim.plant.disturbance import Disturbance, KINDS
from twmr_sim.plant.dynamics import PlantCoefficients, State

# Integer codes of the disturbance kinds, for ``rk4_hold`` (compiled code cannot branch on
# the kind's name cheaply): none 0, constant 1, sinusoid 2, step 3.
DISTURBANCE_CODES = {kind: code for code, kind in enumerate(KINDS)}
_NONE, _CONSTANT, _SINUSOID = (DISTURBANCE_CODES[kind]
                               for kind in ('none', 'constant', 'sinusoid'))


class CodedDisturbance(NamedTuple):
    """A ``Disturbance`` with its kind as an integer code, as ``rk4_hold`` takes it.

    Attributes:
        code: ``DISTURBANCE_CODES`` of the kind.
        offset: (f1, f2) offset [m/s², rad/s²].
        amplitude: (f1, f2) sinusoid amplitude [m/s², rad/s²].
        frequency_hz: sinusoid frequency [Hz].
        phase_rad: sinusoid phase [rad].
        step: (f1, f2) step height [m/s², rad/s²].
        step_time_s: step time [s].
    """

    code: int
    offset: Tuple[Any, Any]
    amplitude: Tuple[Any, Any]
    frequency_hz: Any
    phase_rad: Any
    step: Tuple[Any, Any]
    step_time_s: Any

    @classmethod
    def from_disturbance(cls, disturbance: Disturbance) -> 'CodedDisturbance':
        """Return ``disturbance`` with its kind coded; the numbers are passed on as they are.

        Args:
            disturbance: scalars, or arrays of variants.

        Returns:
            The same fields, ``kind`` replaced by its code.
        """
        kind, offset, amplitude, frequency_hz, phase_rad, step, step_time_s = disturbance
        return cls(DISTURBANCE_CODES[kind], offset, amplitude, frequency_hz, phase_rad, step,
                   step_time_s)


def integrate_hold(state: State, tau_r: Any, tau_l: Any, t0: float, step: float, substeps: int,
                   coefficients: PlantCoefficients, disturbance: Disturbance,
                   xp: Any = SCALAR) -> State:
    """Advance the plant under wheel torques held constant (zero-order hold).

    ``rk4_hold`` with ``xp``'s cos and sin: Python floats (``SCALAR``) or numpy arrays of
    variants (``NUMPY``).

    Args:
        state: plant state (``dynamics.State``), odom frame.
        tau_r: right wheel torque [N·m], held.
        tau_l: left wheel torque [N·m], held.
        t0: time at the start of the hold [s].
        step: RK4 step [s].
        substeps: number of RK4 steps.
        coefficients: the plant's ``PlantCoefficients``.
        disturbance: the disturbance f(t).
        xp: array namespace, ``SCALAR`` or ``NUMPY``.

    Returns:
        The state at t0 + substeps·step.
    """
    return rk4_hold(xp.cos, xp.sin, state, tau_r, tau_l, coefficients,
                    CodedDisturbance.from_disturbance(disturbance), t0, step, substeps)


def rk4_hold(cos: Any, sin: Any, state: State, tau_r: Any, tau_l: Any,
             coefficients: PlantCoefficients, disturbance: CodedDisturbance, t0: float,
             step: float, substeps: int) -> State:
    """Classical RK4 of ``dynamics.state_derivative`` under held wheel torques.

    The plant math of ``integrate_hold``, with the disturbance f(t) of ``Disturbance.at``
    (NOTES §1). Only arithmetic, comparisons and the ``cos`` and ``sin`` passed in, so that
    one definition serves Python floats, numpy arrays and numba's compiled lane loop
    (``twmr_sim.batch.kernels``).

    Args:
        cos: cosine of the scalars or arrays in use (``math.cos``, ``np.cos``).
        sin: sine, likewise.
        state: plant state (``dynamics.State``), odom frame.
        tau_r: right wheel torque [N·m], held.
        tau_l: left wheel torque [N·m], held.
        coefficients: the plant's ``PlantCoefficients``.
        disturbance: the disturbance, kind coded.
        t0: time at the start of the hold [s].
        step: RK4 step [s].
        substeps: number of RK4 steps.

    Returns:
        The state at t0 + substeps·step.
    """
    a, c, f = coefficients.A, coefficients.C, coefficients.F
    b, r = coefficients.b, coefficients.r
    disturbance_code = disturbance.code
    c11, c12, c21, c22 = c
    f11, f12, f21, f22 = f
    base_v = a[0] * tau_r + a[1] * tau_l
    base_w = a[2] * tau_r + a[3] * tau_l
    b_over_r = b / r
    inv_r = 1.0 / r
    half = 0.5 * step
    sixth = step / 6.0
    av0 = av1 = av2 = base_v
    aw0 = aw1 = aw2 = base_w
    sinusoid = stepped = False
    if disturbance_code != _NONE:
        offset1, offset2 = disturbance.offset
        if disturbance_code == _CONSTANT:
            av0 = av1 = av2 = base_v - offset1
            aw0 = aw1 = aw2 = base_w - offset2
        elif disturbance_code == _SINUSOID:
            # f = offset + amplitude · sin θ, θ = 2π f t + phase. (sin θ, cos θ) at the stage
            # times t0 + k·step/2 by rotating by δ = 2π f step/2: two sin/cos pairs per hold
            # instead of three sin per step (which were a third of the batch kernel's time),
            # equal to sin(θ) to a few ulp.
            sinusoid = True
            gain1, gain2 = disturbance.amplitude
            angle = 2.0 * math.pi * disturbance.frequency_hz * t0 + disturbance.phase_rad
            wave, wave_cos = sin(angle), cos(angle)
            turn = 2.0 * math.pi * disturbance.frequency_hz * half
            turn_sin, turn_cos = sin(turn), cos(turn)
        else:  # f = offset + step · [t ≥ step time]
            stepped = True
            gain1, gain2 = disturbance.step
    step_time_s = disturbance.step_time_s
    x, y, phi, v, w, theta_r, theta_l = state
    for i in range(substeps):
        if sinusoid:
            on0 = wave
            wave, wave_cos = (wave * turn_cos + wave_cos * turn_sin,
                              wave_cos * turn_cos - wave * turn_sin)
            on1 = wave
            wave, wave_cos = (wave * turn_cos + wave_cos * turn_sin,
                              wave_cos * turn_cos - wave * turn_sin)
            on2 = wave
        elif stepped:
            t = t0 + i * step
            on0 = (t >= step_time_s) * 1.0
            on1 = (t + half >= step_time_s) * 1.0
            on2 = (t + step >= step_time_s) * 1.0
        if sinusoid or stepped:
            av0, aw0 = base_v - (offset1 + gain1 * on0), base_w - (offset2 + gain2 * on0)
            av1, aw1 = base_v - (offset1 + gain1 * on1), base_w - (offset2 + gain2 * on1)
            av2, aw2 = base_v - (offset1 + gain1 * on2), base_w - (offset2 + gain2 * on2)
        # stage 1 at (x, …); each stage: ẋ = v cos φ, ẏ = v sin φ, φ̇ = ω, ż as in dynamics
        dv1 = av0 - w * (c11 * v + c12 * w) - (f11 * v + f12 * w)
        dw1 = aw0 - w * (c21 * v + c22 * w) - (f21 * v + f22 * w)
        cp1, sp1 = cos(phi), sin(phi)
        v2, w2, phi2 = v + half * dv1, w + half * dw1, phi + half * w
        dv2 = av1 - w2 * (c11 * v2 + c12 * w2) - (f11 * v2 + f12 * w2)
        dw2 = aw1 - w2 * (c21 * v2 + c22 * w2) - (f21 * v2 + f22 * w2)
        cp2, sp2 = cos(phi2), sin(phi2)
        v3, w3, phi3 = v + half * dv2, w + half * dw2, phi + half * w2
        dv3 = av1 - w3 * (c11 * v3 + c12 * w3) - (f11 * v3 + f12 * w3)
        dw3 = aw1 - w3 * (c21 * v3 + c22 * w3) - (f21 * v3 + f22 * w3)
        cp3, sp3 = cos(phi3), sin(phi3)
        v4, w4, phi4 = v + step * dv3, w + step * dw3, phi + step * w3
        dv4 = av2 - w4 * (c11 * v4 + c12 * w4) - (f11 * v4 + f12 * w4)
        dw4 = aw2 - w4 * (c21 * v4 + c22 * w4) - (f21 * v4 + f22 * w4)
        cp4, sp4 = cos(phi4), sin(phi4)
        x = x + sixth * (v * cp1 + 2.0 * (v2 * cp2 + v3 * cp3) + v4 * cp4)
        y = y + sixth * (v * sp1 + 2.0 * (v2 * sp2 + v3 * sp3) + v4 * sp4)
        ds = sixth * (v + 2.0 * (v2 + v3) + v4)
        dphi = sixth * (w + 2.0 * (w2 + w3) + w4)
        theta_r = theta_r + (ds * inv_r + dphi * b_over_r)
        theta_l = theta_l + (ds * inv_r - dphi * b_over_r)
        phi = phi + dphi
        v = v + sixth * (dv1 + 2.0 * (dv2 + dv3) + dv4)
        w = w + sixth * (dw1 + 2.0 * (dw2 + dw3) + dw4)
    return (x, y, phi, v, w, theta_r, theta_l)
