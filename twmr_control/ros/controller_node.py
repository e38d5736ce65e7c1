# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``controller_node``: KC + ISMC on odometry and a moving reference → per-wheel torques.

Topics (relative names, so namespaces and remaps work):
    odom (nav_msgs/Odometry, in)          pose of M in odom, twist (v, ω) in base_link
    reference (nav_msgs/Odometry, in)     the reference point R and (v_r, ω_r); transient local
    wheel_torques (std_msgs/Float64MultiArray, out)   [τ_right, τ_left] [N·m]; remap to
        /effort_controller/commands to drive a ros2_control JointGroupEffortController
    ~/state (std_msgs/Float64MultiArray, out)  the step's internals, with the reference R it
        used; ``layout.dim[0].label`` names the fields (STATE_FIELDS), so the message
        describes itself
    ~/active (std_msgs/Bool, out, transient local)  True from the first step computed, False
        on an odometry timeout, True again when odometry is back (``path_node`` holds the
        trajectory meanwhile)
Service: ~/reset (std_srvs/Trigger) clears the integral state.

One computation per odometry message, with the reference valid at its stamp: the one with
the same stamp when it exists (lockstep simulation), else the latest reference carried
forward to the stamp along its own (v_r, ω_r). With ``reference_sync: exact`` (``auto`` under
sim time) an odometry message waits for its reference up to ``reference_timeout_s``; one
message waits at a time, and a newer one replaces it (the older is dropped as stale) without
restarting the wait. Stamps only move forward: odometry that is non-finite or not newer than
the last one computed is dropped, counted in ~/state and warned about (throttled).
No odometry for ``odom_timeout_s`` (steady clock) → one zero-torque command and a warning; the
integral is frozen, and restarts from zero when odometry returns, so S starts at e_v again
with no jump from a stale integral.

``odom_qos: auto`` follows the sync: with ``exact`` (a lockstep plant, which waits for the
answer to every state) reliable, so no state goes unanswered; with ``extrapolate`` (wall time,
a real robot) best effort (``twmr_control.ros.node.CONTROL_QOS``), because after an outage a reliable
reader first gets the writer's backlog (up to a second of the robot standing still) and
computes on it in one burst, winding the integral up on a loop that was not closed. A lost
sample is one step fewer (the integral's step is the time between the stamps computed).
Under exact sync a backlog whose stamps have no reference yet (the path's clock stopped with
the plant's, as across a partition) collapses into the one message waiting; a free-running
simulation under sim time whose path kept its clock should set ``best_effort``. A live change
subscribes again.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Bool, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from twmr_control.core.controller import (
    ControllerConfig,
    ControllerState,
    ControlOutput,
    control_step,
    controller_config_from_parameters,
)
from twmr_control.core.time import NS_PER_S
from twmr_control.core.reference import ReferenceBuffer
from twmr_control.core.trajectory import ReferencePoint
from twmr_control.core.errors import ParameterError, TwmrError
from twmr_control.ros.node import (
    ACCEPT,
    CONTROL_QOS,
    current_values,
    declare_all,
    LATCHED_QOS,
    packaged_defaults,
    ParamInfo,
    refuse,
    run_node,
    STREAM_QOS,
    TwmrNode,
)
from twmr_control.ros.conversions import read_odometry
from twmr_control.core.validation import choice, positive

# t [s] is for reading; stamp_sec and stamp_nanosec give the odometry stamp exactly (a float
# t loses ~240 ns at wall-clock times), step counts the state messages (0, 1, …) so that a
# reader sees one it missed.
STATE_FIELDS = ('t', 'e1', 'e2', 'e3', 'v_d', 'omega_d', 'e_v1', 'e_v2', 's1', 's2', 'u1', 'u2',
                'tau_r', 'tau_l', 'x_r', 'y_r', 'phi_r', 'v_r', 'omega_r', 'saturated',
                'dropped_nonfinite', 'dropped_stale', 'odom_timeouts', 'stamp_sec',
                'stamp_nanosec', 'step')
REFERENCE_SYNC = ('auto', 'exact', 'extrapolate')
ODOM_QOS = ('auto', 'reliable', 'best_effort')
NODE_DEFAULTS: Dict[str, Any] = {'odom_timeout_s': 0.5, 'reference_sync': 'auto',
                                 'reference_timeout_s': 0.2, 'reference_max_gap_s': 10.0,
                                 'odom_qos': 'auto'}

PARAMETERS = {
    'control_rate_hz': ParamInfo('nominal control rate [Hz]', 1.0, 10000.0, read_only=True),
    'robot.*': ParamInfo('controller model: robot parameter (Table 1), SI units',
                         -100.0, 10000.0),
    'model_scale.*': ParamInfo('factor on the model robot parameter (mismatch studies)',
                               0.01, 100.0),
    'gains.*': ParamInfo('KC / ISMC gain (paper §IV)', 0.0, 1.0e6),
    'law': ParamInfo('ismc | computed_torque | computed_torque_high_gain'),
    'switching': ParamInfo('sign | sat | tanh'),
    'boundary_layer': ParamInfo('boundary layer width Φ for sat / tanh', 1e-9, 1.0e3),
    'torque_limit_nm': ParamInfo('per-wheel torque limit [N·m], 0 = none', 0.0, 1.0e4),
    'odom_timeout_s': ParamInfo('no odometry this long (steady clock) → zero torque [s]',
                                0.001, 3600.0),
    'reference_sync': ParamInfo('auto | exact | extrapolate (see node docstring)'),
    'reference_timeout_s': ParamInfo('exact sync: longest wait for a matching reference [s]',
                                     0.0, 60.0),
    'reference_max_gap_s': ParamInfo('longest time a reference is carried forward or back to '
                                     'an odometry stamp [s]', 1e-3, 3600.0),
    'odom_qos': ParamInfo('auto (reliable under exact sync, else best effort) | reliable | '
                          'best_effort: how odom is read'),
}
WARN_PERIOD_S = 1.0


def read_reference(msg: Odometry) -> Tuple[int, ReferencePoint]:
    t_ns, x, y, phi, v, omega = read_odometry(msg)
    return t_ns, ReferencePoint(x, y, phi, v, omega)


class ControllerNode(TwmrNode):
    """Thin ROS wrapper around ``control_step`` (module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('controller_node', **kwargs)
        self._odom_sub: Any = None
        defaults = packaged_defaults('controller_node', NODE_DEFAULTS)
        self._names = list(defaults)
        self._apply(declare_all(self, defaults, PARAMETERS))
        self.state = ControllerState()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._torque_pub = self.publisher(Float64MultiArray, 'wheel_torques', STREAM_QOS)
        self._state_pub = self.publisher(Float64MultiArray, '~/state', STREAM_QOS)
        self._active_pub = self.publisher(Bool, '~/active', LATCHED_QOS)
        self._active = False
        self._subscribe_odometry()
        self.subscription(Odometry, 'reference', self._on_reference, LATCHED_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self._check_timeouts, clock=self._steady)

        self._torque_msg = Float64MultiArray()
        self._state_msg = Float64MultiArray()
        self._state_msg.layout.dim = [MultiArrayDimension(
            label=','.join(STATE_FIELDS), size=len(STATE_FIELDS), stride=len(STATE_FIELDS))]
        self._references = ReferenceBuffer()
        self._pending: Optional[Tuple[Tuple[int, float, float, float, float, float], float]] = None
        self._last_stamp_ns: Optional[int] = None
        self._last_odom_wall: Optional[float] = None
        self._timed_out = False
        self.published_torques = 0
        self.published_states = 0
        self.published_active = 0
        self.dropped_nonfinite = 0
        self.dropped_stale = 0
        self.odom_timeouts = 0
        self._last_warning: Dict[str, float] = {}
        # In-process observers (the ``twmr run`` graph): f(t_ns, measurement, reference, output)
        self.output_listeners: List[Callable[[int, Tuple[float, ...], ReferencePoint,
                                              ControlOutput], None]] = []

    # ------------------------------------------------------------ parameters
    def _validated(self, flat: Dict[str, Any]) -> Tuple[ControllerConfig, Dict[str, Any]]:
        node_only = {
            'odom_timeout_s': positive('controller_node.odom_timeout_s', flat['odom_timeout_s']),
            'reference_sync': choice('controller_node.reference_sync', flat['reference_sync'],
                                     REFERENCE_SYNC),
            'reference_timeout_s': float(flat['reference_timeout_s']),
            'reference_max_gap_s': positive('controller_node.reference_max_gap_s',
                                            flat['reference_max_gap_s']),
            'odom_qos': choice('controller_node.odom_qos', flat['odom_qos'], ODOM_QOS),
        }
        return controller_config_from_parameters(flat), node_only

    def _apply(self, flat: Dict[str, Any]) -> None:
        try:
            config, node_only = self._validated(flat)
        except ParameterError as exc:
            raise TwmrError(str(exc)) from None
        self.config = config
        self._odom_timeout_s = node_only['odom_timeout_s']
        sync = node_only['reference_sync']
        if sync == 'auto':  # a live use_sim_time change is in ``flat`` before it is set
            sim_time = flat.get('use_sim_time', self.get_parameter('use_sim_time').value)
            sync = 'exact' if sim_time else 'extrapolate'
        self._exact = sync == 'exact'
        reliable = {'auto': self._exact, 'reliable': True, 'best_effort': False}
        self._odom_qos = STREAM_QOS if reliable[node_only['odom_qos']] else CONTROL_QOS
        self._reference_timeout_s = node_only['reference_timeout_s']
        self._max_gap_ns = round(node_only['reference_max_gap_s'] * 1e9)

    def _on_set_parameters(self, parameters: List[Any]) -> Any:
        """Live changes: validated as a whole, applied from the next step on."""
        flat = current_values(self, self._names, parameters)
        try:
            self._validated(flat)
        except ParameterError as exc:
            return refuse(str(exc))
        self._apply(flat)
        self._subscribe_odometry()
        return ACCEPT

    def _subscribe_odometry(self) -> None:
        """``odom`` read with ``odom_qos`` (module docstring); when that changed, the new
        reader is made first and what waits in the old one is taken before it goes, so only
        a message in flight at that instant, before the new reader is matched, can be lost."""
        old = self._odom_sub
        if old is not None and old.qos_profile == self._odom_qos:
            return
        self._odom_sub = self.subscription(Odometry, 'odom', self._on_odometry, self._odom_qos)
        if old is not None:
            with old.handle:
                taken = old.handle.take_message(Odometry, False)
                while taken is not None:
                    self._on_odometry(taken[0])
                    taken = old.handle.take_message(Odometry, False)
            self.destroy_subscription(old)

    # ------------------------------------------------------------ callbacks
    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warning.get(key, -math.inf) >= WARN_PERIOD_S:
            self._last_warning[key] = now
            self.get_logger().warning(text)

    def _on_reference(self, msg: Odometry) -> None:
        t_ns, reference = read_reference(msg)
        if not all(map(math.isfinite, reference)):
            self._warn('reference', 'dropped a non-finite reference')
            return
        self._references.add(t_ns, reference)
        if self._pending is not None and (not self._exact or t_ns >= self._pending[0][0]):
            odometry, _ = self._pending
            self._pending = None
            self._compute(odometry)

    def _on_odometry(self, msg: Odometry) -> None:
        odometry = read_odometry(msg)
        t_ns = odometry[0]
        if not all(map(math.isfinite, odometry[1:])):
            self.dropped_nonfinite += 1
            self._warn('nonfinite', f'dropped odometry with non-finite values at t = '
                                    f'{t_ns * 1e-9:.3f} s ({self.dropped_nonfinite} so far)')
            return
        if self._last_stamp_ns is not None and t_ns <= self._last_stamp_ns:
            self._drop_stale(t_ns, f'not newer than {self._last_stamp_ns * 1e-9:.3f} s')
            return
        self._last_odom_wall = time.monotonic()
        if self._timed_out:
            self._timed_out = False
            self.state.reset()
            self.get_logger().info('odometry is back: integral restarted from zero')
        if self._exact and not self._references.has(t_ns):
            self._wait_for_reference(odometry)
            return
        self._compute(odometry)

    def _wait_for_reference(self, odometry: Tuple[int, float, float, float, float, float]
                            ) -> None:
        """Make ``odometry`` the one message waiting for its reference. Of it and a message
        already waiting the older is dropped as stale, and the wait goes on from when it
        began, so that under a stalled reference stream the ``reference_timeout_s``
        fallback still fires instead of restarting with every odometry message."""
        since = time.monotonic()
        if self._pending is not None:
            waiting, since = self._pending
            if waiting[0] == odometry[0]:
                return  # the same message again (a duplicate): it waits on
            if waiting[0] > odometry[0]:
                self._drop_stale(odometry[0], f'not newer than {waiting[0] * 1e-9:.3f} s, '
                                              'which waits for its reference')
                return
            self._drop_stale(waiting[0], 'replaced while waiting for its reference')
        self._pending = (odometry, since)

    def _drop_stale(self, t_ns: int, why: str) -> None:
        self.dropped_stale += 1
        self._warn('stale', f'dropped odometry stamped {t_ns * 1e-9:.3f} s: {why} '
                            f'({self.dropped_stale} so far)')

    def _compute(self, odometry: Tuple[int, float, float, float, float, float]) -> None:
        t_ns, x, y, phi, v, omega = odometry
        reference = self._references.at(t_ns, self._max_gap_ns)
        if reference is None:
            self._wait_for_reference(odometry)
            self._warn('noref', f'no reference within {self._max_gap_ns * 1e-9:g} s of the '
                                f'odometry stamp {t_ns * 1e-9:.3f} s; waiting (if references '
                                'do arrive, their clock differs from the odometry\'s)')
            return
        self._last_stamp_ns = t_ns
        if self._pending is not None and self._pending[0][0] <= t_ns:
            # older than the one computed: never computed after it (no step back in t)
            self._drop_stale(self._pending[0][0], f'older than {t_ns * 1e-9:.3f} s, computed '
                                                  'while it waited')
            self._pending = None
        t = t_ns * 1e-9
        output = control_step(self.state, self.config, t, x, y, phi, v, omega, *reference)
        tau_r, tau_l = output.tau_r, output.tau_l
        if not (math.isfinite(tau_r) and math.isfinite(tau_l)):  # never publish NaN/Inf
            self.dropped_nonfinite += 1
            self.state.reset()
            self._warn('nonfinite_out', 'control law gave a non-finite torque; sent zero')
            tau_r = tau_l = 0.0
        self._torque_msg.data = [tau_r, tau_l]
        self._torque_pub.publish(self._torque_msg)
        self.published_torques += 1
        self._state_msg.data = [t, output.e1, output.e2, output.e3, output.v_d, output.omega_d,
                                output.e_v1, output.e_v2, output.s1, output.s2, output.u1,
                                output.u2, tau_r, tau_l, *reference, float(output.saturated),
                                float(self.dropped_nonfinite), float(self.dropped_stale),
                                float(self.odom_timeouts), float(t_ns // NS_PER_S),
                                float(t_ns % NS_PER_S), float(self.published_states)]
        self._state_pub.publish(self._state_msg)
        self.published_states += 1
        if not self._active:
            self._set_active(True)
        for listener in self.output_listeners:
            listener(t_ns, odometry[1:], reference, output)

    def _check_timeouts(self) -> None:
        now = time.monotonic()
        if (self._last_odom_wall is not None and not self._timed_out
                and now - self._last_odom_wall > self._odom_timeout_s):
            self._timed_out = True
            self.odom_timeouts += 1
            if self._pending is not None:  # from before the stop: never computed after it
                self._drop_stale(self._pending[0][0], 'still waiting at the odometry timeout')
                self._pending = None
            self._torque_msg.data = [0.0, 0.0]
            self._torque_pub.publish(self._torque_msg)
            self.published_torques += 1
            if self._active:
                self._set_active(False)
            self.get_logger().warning(
                f'no odometry for {self._odom_timeout_s:g} s: sent zero torque, integral frozen')
        if self._pending is not None and now - self._pending[1] > self._reference_timeout_s \
                and self._references.latest is not None:
            odometry, _ = self._pending
            self._pending = None
            self._warn('refwait', 'no reference with the odometry stamp; carried the latest '
                                  'forward')
            self._compute(odometry)

    def _set_active(self, active: bool) -> None:
        self._active = active
        self._active_pub.publish(Bool(data=active))
        self.published_active += 1

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self.state.reset()
        response.success = True
        response.message = 'integral state cleared'
        return response


def main(args: Optional[List[str]] = None) -> int:
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
