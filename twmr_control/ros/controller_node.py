# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``controller_node``: KC + ISMC on odometry and a moving reference → per-wheel torques.

With ``output: twist`` (velocity-interface robots: diff_drive_controller, Nav2 bases) it sends
the kinematic controller's (v_d, ω_d) (Eq. 18) on ``cmd_vel`` instead, within the velocity
limits (``twmr_control.core.velocity_command``); the ISMC and the computed torque are not used.

Topics (relative names, so namespaces and remaps work):
    odom (nav_msgs/Odometry, in): pose of M in odom, twist (v, ω) in base_link.
    reference (nav_msgs/Odometry, in, transient local): R and (v_r, ω_r).
    reference_accel (geometry_msgs/AccelStamped, in, transient local): (v̇_r, ω̇_r) of the
        reference of the same stamp, in linear.x and angular.z; used in ż_d (Eq. 18') when
        ``accel_feedforward``. None ever: ż_d as NOTES §3.
    wheel_torques (std_msgs/Float64MultiArray, out; output torque): [τ_right, τ_left] [N·m];
        remap to /effort_controller/commands for a ros2_control JointGroupEffortController.
    cmd_vel (geometry_msgs/TwistStamped, out; output twist): (v, ω) in linear.x [m/s],
        angular.z [rad/s], stamped with the odometry's stamp, frame its child_frame_id; on
        the ISMC's fields of ~/state NaN, v_d and omega_d the command sent.
    ~/state (std_msgs/Float64MultiArray, out): the step's internals and the reference used;
        ``layout.dim[0].label`` names the fields (``STATE_FIELDS``).
    ~/active (std_msgs/Bool, out, transient local): True from the first step, False from an
        odometry timeout until odometry is back.
    path_node/goal (geometry_msgs/PoseStamped, in, transient local): the end of the
        trajectory, stamped with the time the reference gets there.
    ~/goal_reached (std_msgs/Bool, out, transient local): False, then True at the first
        step from the goal's stamp on that is at the goal (``twmr_control.core.goal``, with
        ``goal_*``); False again on a new goal.

Service ~/reset (std_srvs/Trigger) clears the integral. Parameters: ``CONTROLLER_SCHEMA``.
Which odometry is computed with which reference: ``twmr_control.core.pairing``. How odom is
read (``odom_qos``), the odometry timeout and the restart of the integral: README, "The ROS 2
graph" and "Robustness".
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable, Dict, List, Optional

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Bool, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from twmr_control.core.controller import (
    control_step,
    controller_config_from_parameters,
    CONTROLLER_SCHEMA,
    ControllerState,
    ControlOutput,
)
from twmr_control.core.errors import ParameterError
from twmr_control.core.goal import at_goal
from twmr_control.core.pairing import Odometry as OdometrySample
from twmr_control.core.pairing import OdometryPairing, Pair
from twmr_control.core.time import NS_PER_S
from twmr_control.core.trajectory.points import ReferenceAccel, ReferencePoint
from twmr_control.core.velocity_command import twist_step, VelocityLimiter
from twmr_control.ros.conversions import fill_twist, read_accel, read_odometry, stamp_to_ns
from twmr_control.ros.node import (
    ACCEPT,
    CONTROL_QOS,
    current_values,
    declare_schema,
    LATCHED_QOS,
    refuse,
    run_node,
    STREAM_QOS,
    TwmrNode,
)

# t [s] is for reading; stamp_sec and stamp_nanosec give the odometry stamp exactly (a float
# t loses ~240 ns at wall-clock times), step counts the state messages (0, 1, …) so that a
# reader sees one it missed. dv_r, domega_r: the reference's accelerations used (NaN: none).
STATE_FIELDS = ('t', 'e1', 'e2', 'e3', 'v_d', 'omega_d', 'e_v1', 'e_v2', 's1', 's2', 'u1', 'u2',
                'tau_r', 'tau_l', 'x_r', 'y_r', 'phi_r', 'v_r', 'omega_r', 'saturated',
                'dropped_nonfinite', 'dropped_stale', 'odom_timeouts', 'stamp_sec',
                'stamp_nanosec', 'step', 'dv_r', 'domega_r')
WARN_PERIOD_S = 1.0
OutputListener = Callable[[int, OdometrySample, ReferencePoint, ControlOutput], None]


class ControllerNode(TwmrNode):
    """Thin ROS wrapper around ``OdometryPairing`` and ``control_step`` (module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('controller_node', **kwargs)
        self._odom_sub: Any = None
        self._last_warning: Dict[str, float] = {}
        self.pairing = OdometryPairing(True, 0, 0.0, notice=self._warn)
        self._configure(declare_schema(self, CONTROLLER_SCHEMA))
        self.state = ControllerState()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.twist_output = self.config.output == 'twist'  # read-only
        self.limiter = VelocityLimiter(self.config.velocity_limits, 1.0 / self.config.rate_hz)
        if self.twist_output:
            self._twist_pub = self.publisher(TwistStamped, 'cmd_vel', STREAM_QOS)
        else:
            self._torque_pub = self.publisher(Float64MultiArray, 'wheel_torques', STREAM_QOS)
        self._twist_msg = TwistStamped()
        self._twist_msg.header.frame_id = 'base_link'
        self._state_pub = self.publisher(Float64MultiArray, '~/state', STREAM_QOS)
        self._active_pub = self.publisher(Bool, '~/active', LATCHED_QOS)
        self._active = False
        self._goal_pub = self.publisher(Bool, '~/goal_reached', LATCHED_QOS)
        self._goal_ns: Optional[int] = None
        self.goal_reached = False
        self.published_goal_reached = 0
        self._publish_goal_reached(False)
        self.subscription(PoseStamped, 'path_node/goal', self._on_goal, LATCHED_QOS)
        self._subscribe_odometry()
        self.subscription(Odometry, 'reference', self._on_reference, LATCHED_QOS)
        self.subscription(AccelStamped, 'reference_accel', self._on_reference_accel,
                          LATCHED_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self._check_timeouts, clock=self._steady)

        self._torque_msg = Float64MultiArray()
        self._state_msg = Float64MultiArray()
        self._state_msg.layout.dim = [MultiArrayDimension(
            label=','.join(STATE_FIELDS), size=len(STATE_FIELDS), stride=len(STATE_FIELDS))]
        self._last_odom_wall: Optional[float] = None
        self._timed_out = False
        self.published_torques = 0
        self.published_twists = 0
        self.published_states = 0
        self.published_active = 0
        self.odom_timeouts = 0
        # In-process observers (the ``twmr run`` graph): f(t_ns, odometry, reference, output)
        self.output_listeners: List[OutputListener] = []

    @property
    def dropped_nonfinite(self) -> int:
        """Odometry messages (and torques) dropped for non-finite values."""
        return self.pairing.dropped_nonfinite

    @property
    def dropped_stale(self) -> int:
        """Odometry messages dropped as not newer than one computed or waiting."""
        return self.pairing.dropped_stale

    # ------------------------------------------------------------ parameters
    def _configure(self, flat: Dict[str, Any], apply: bool = True) -> None:
        """Check a complete parameter set (raises ParameterError); apply it unless told not."""
        prefix = self.get_name()
        config = controller_config_from_parameters(flat, prefix)
        sync = flat['reference_sync']
        if sync == 'auto':  # a live use_sim_time change is in ``flat`` before it is set
            sim_time = flat.get('use_sim_time', self.get_parameter('use_sim_time').value)
            sync = 'exact' if sim_time else 'extrapolate'
        exact = sync == 'exact'
        if not apply:
            return
        self.config = config
        if hasattr(self, 'limiter'):
            self.limiter.limits = config.velocity_limits
        self._odom_timeout_s = flat['odom_timeout_s']
        reliable = {'auto': exact, 'reliable': True, 'best_effort': False}[flat['odom_qos']]
        self._odom_qos = STREAM_QOS if reliable else CONTROL_QOS
        self.pairing.configure(exact, round(flat['reference_max_gap_s'] * NS_PER_S),
                               flat['reference_timeout_s'])

    def _on_set_parameters(self, parameters: List[Any]) -> Any:
        """Live changes: checked as a whole, applied from the next step on."""
        flat = current_values(self, CONTROLLER_SCHEMA.names, parameters)
        flat.update({p.name: p.value for p in parameters if p.name == 'use_sim_time'})
        try:
            self._configure(flat, apply=False)
        except ParameterError as exc:
            return refuse(str(exc))
        self._configure(CONTROLLER_SCHEMA.check(flat, self.get_name()))
        self._subscribe_odometry()
        return ACCEPT

    def _subscribe_odometry(self) -> None:
        """Read ``odom`` with ``odom_qos``; on a change, make the new reader first.

        What waits in the old reader is taken before it goes, so only a message in flight at
        that instant, before the new reader is matched, can be lost.
        """
        old = self._odom_sub
        if old is not None and old.qos_profile == self._odom_qos:
            return
        self._odom_sub = self.subscription(Odometry, 'odom', self._on_odometry, self._odom_qos)
        if old is not None:
            # rclpy has no public take on Jazzy; this is what rclpy.wait_for_message does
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
        t_ns, *values = read_odometry(msg)
        self._compute(self.pairing.add_reference(t_ns, ReferencePoint(*values),
                                                 time.monotonic()))

    def _publish_goal_reached(self, reached: bool) -> None:
        self.goal_reached = reached
        self._goal_pub.publish(Bool(data=reached))
        self.published_goal_reached += 1

    def _on_goal(self, msg: PoseStamped) -> None:
        self._goal_ns = stamp_to_ns(msg.header.stamp)
        if self.goal_reached:
            self._publish_goal_reached(False)

    def _check_goal(self, t_ns: int, odometry: OdometrySample,
                    reference: ReferencePoint) -> None:
        if self._goal_ns is None or self.goal_reached or t_ns < self._goal_ns:
            return
        if at_goal(*odometry[1:], *reference, self.config.goal):
            self._publish_goal_reached(True)
            self.get_logger().info(f'goal reached at t = {t_ns * 1e-9:.3f} s')

    def _on_reference_accel(self, msg: AccelStamped) -> None:
        t_ns, dv, domega = read_accel(msg)
        self._compute(self.pairing.add_accel(t_ns, ReferenceAccel(dv, domega),
                                             time.monotonic()))

    def _on_odometry(self, msg: Odometry) -> None:
        odometry = OdometrySample(*read_odometry(msg))
        if not self.pairing.accept(odometry):
            return
        if msg.child_frame_id:
            self._twist_msg.header.frame_id = msg.child_frame_id
        self._last_odom_wall = now = time.monotonic()
        if self._timed_out:
            self._timed_out = False
            self.state.reset()
            self.limiter.reset()
            self.get_logger().info('odometry is back: integral restarted from zero')
        self._compute(self.pairing.match(odometry, now))

    def _compute(self, pair: Optional[Pair]) -> None:
        if pair is None:
            return
        odometry, reference, accel = pair
        t_ns = odometry.t_ns
        t = t_ns * 1e-9
        if self.twist_output:
            output = twist_step(self.limiter, self.config, t, odometry, reference, accel)
            tau_r, tau_l = output.tau_r, output.tau_l
            if not (math.isfinite(output.v_d) and math.isfinite(output.omega_d)):
                self.pairing.dropped_nonfinite += 1  # never publish NaN/Inf: no command
                self.limiter.reset()
                self._warn('nonfinite_out', 'kinematic law gave a non-finite velocity; '
                           'sent nothing')
                return
            self._twist_pub.publish(fill_twist(self._twist_msg, t_ns, output.v_d,
                                               output.omega_d))
            self.published_twists += 1
        else:
            output = control_step(self.state, self.config, t, odometry, reference, accel)
            tau_r, tau_l = output.tau_r, output.tau_l
            if not (math.isfinite(tau_r) and math.isfinite(tau_l)):  # never publish NaN/Inf
                self.pairing.dropped_nonfinite += 1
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
                                float(t_ns % NS_PER_S), float(self.published_states),
                                *(accel if accel is not None else (math.nan, math.nan))]
        self._state_pub.publish(self._state_msg)
        self.published_states += 1
        if not self._active:
            self._set_active(True)
        self._check_goal(t_ns, odometry, reference)
        for listener in self.output_listeners:
            listener(t_ns, odometry, reference, output)

    def _check_timeouts(self) -> None:
        now = time.monotonic()
        if (self._last_odom_wall is not None and not self._timed_out
                and now - self._last_odom_wall > self._odom_timeout_s):
            self._timed_out = True
            self.odom_timeouts += 1
            # from before the stop: never computed after it
            self.pairing.drop_pending('still waiting at the odometry timeout')
            if self.twist_output:
                self._twist_pub.publish(fill_twist(   # stamped now: when it is decided
                    self._twist_msg, self.get_clock().now().nanoseconds, 0.0, 0.0))
                self.published_twists += 1
                self.limiter.reset()
            else:
                self._torque_msg.data = [0.0, 0.0]
                self._torque_pub.publish(self._torque_msg)
                self.published_torques += 1
            if self._active:
                self._set_active(False)
            self.get_logger().warning(
                f'no odometry for {self._odom_timeout_s:g} s: sent a zero '
                f'{"velocity" if self.twist_output else "torque"}, integral frozen')
        self._compute(self.pairing.poll(now))

    def _set_active(self, active: bool) -> None:
        self._active = active
        self._active_pub.publish(Bool(data=active))
        self.published_active += 1

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self.state.reset()
        self.limiter.reset()
        response.success = True
        response.message = 'integral state cleared'
        return response


def main(args: Optional[List[str]] = None) -> int:
    """The ``controller_node`` executable (``twmr_control.ros.node.run_node``)."""
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
