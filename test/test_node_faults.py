# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Faults at the nodes' boundaries (STYLE.md, Bad input), with real nodes and DDS.

- the controller drops odometry that is non-finite or not newer than the last, and counts it
  in ``~/state``;
- the plant refuses torque commands of the wrong length or non-finite, and in lockstep keeps
  waiting for a valid reply;
- out-of-range parameters are refused live (``set_parameters`` and the ``~/set_parameters``
  service), a valid change acts from the next step;
- odometry timeout: one zero-torque command, then the integral restarts when odometry is back.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Dict, List, Optional, Tuple

from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from ros_helpers import (
    LATCHED,
    PERIOD_NS,
    QUIET_S,
    REFERENCE,
    RELIABLE,
    shut_down,
    spin_for,
    spin_until,
    state_of,
)
from std_msgs.msg import Bool, Float64MultiArray

from twmr_control.core.controller import control_step, ControllerState, Measurement
from twmr_control.core.reference import carry_forward
from twmr_control.core.tracking import tracking_error
from twmr_control.core.trajectory import ReferencePoint
from twmr_control.ros.controller_node import ControllerNode
from twmr_control.ros.conversions import fill_odometry, read_odometry
from twmr_sim.errors import SimulationError
from twmr_sim.ros.plant_node import PlantNode

LONG_TIMEOUT = Parameter('odom_timeout_s', value=60.0)  # never, unless a test wants it





def measured_at(k: int) -> Tuple[float, float, float, float, float]:
    """Odometry at step k: 1 cm behind and 5 mm beside the reference, turned 0.02 rad."""
    return (0.24 + 0.0005 * k, 0.395, -0.02, 0.045, 0.01)


class Rig:
    """Test nodes and the nodes under test on one executor, destroyed in reverse order."""

    def __init__(self, context: Any) -> None:
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.nodes: List[Node] = []

    def add(self, node: Node) -> Any:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        shut_down(self.executor, self.nodes)


@pytest.fixture
def rig(ros_context):
    made = Rig(ros_context)
    yield made
    made.close()


class ControllerDriver(Node):
    """Publishes odometry and the reference to one controller and collects its answers."""

    def __init__(self, context: Any, namespace: str = '') -> None:
        super().__init__('fault_driver', namespace=namespace, context=context)
        self.odom_pub = self.create_publisher(Odometry, 'odom', RELIABLE)
        self.reference_pub = self.create_publisher(Odometry, 'reference', LATCHED)
        self.torques: List[Tuple[float, ...]] = []
        self.states: List[Dict[str, float]] = []
        self.create_subscription(Float64MultiArray, 'wheel_torques',
                                 lambda msg: self.torques.append(tuple(msg.data)), RELIABLE)
        self.create_subscription(Float64MultiArray, 'controller_node/state',
                                 lambda msg: self.states.append(state_of(msg)), RELIABLE)
        self.active: List[bool] = []
        self.create_subscription(Bool, 'controller_node/active',
                                 lambda msg: self.active.append(msg.data), LATCHED)
        self.sent: List[Odometry] = []

    def publish_reference(self, t_ns: int, reference: ReferencePoint = REFERENCE) -> None:
        msg = Odometry()
        msg.header.frame_id = 'odom'
        self.reference_pub.publish(fill_odometry(msg, t_ns, *reference))

    def publish_odometry(self, t_ns: int, measured: Tuple[float, ...]) -> Odometry:
        msg = fill_odometry(Odometry(), t_ns, *measured)
        msg.header.frame_id = 'odom'
        self.odom_pub.publish(msg)
        self.sent.append(msg)
        return msg

    def connected(self) -> bool:
        return (self.odom_pub.get_subscription_count() >= 1
                and self.reference_pub.get_subscription_count() >= 1
                and self.count_publishers(self.resolve_topic_name('wheel_torques')) >= 1
                and self.count_publishers(self.resolve_topic_name('controller_node/state')) >= 1)


class ControllerUnderTest:
    """A controller, its driver and one reference (wall time: extrapolated from it)."""

    def __init__(self, rig: Rig, namespace: str = '',
                 overrides: Tuple[Parameter, ...] = (LONG_TIMEOUT,),
                 t0_ns: Optional[int] = None) -> None:
        self.rig = rig
        self.driver = rig.add(ControllerDriver(rig.context, namespace))
        self.controller = rig.add(ControllerNode(
            context=rig.context, namespace=namespace, parameter_overrides=list(overrides)))
        spin_until(rig.executor, self.driver.connected, 'driver and controller to match')
        self.t0_ns = time.time_ns() if t0_ns is None else t0_ns
        # R stamped with the first odometry: whichever of the two the executor takes first,
        # the first step has its reference at once (an older R would make it wait
        # reference_timeout_s, see test_controller_swap)
        self.reference_ns = self.stamp(1)
        self.driver.publish_reference(self.reference_ns)

    def stamp(self, k: int) -> int:
        return self.t0_ns + k * PERIOD_NS

    def step(self, t_ns: int, measured: Tuple[float, ...]) -> Dict[str, float]:
        """One odometry message; wait for its torque and its state."""
        torques, states = len(self.driver.torques), len(self.driver.states)
        self.driver.publish_odometry(t_ns, measured)
        spin_until(self.rig.executor, lambda: len(self.driver.torques) > torques
                   and len(self.driver.states) > states, f'the answer to odometry {t_ns}')
        return self.driver.states[-1]

    def refused(self, t_ns: int, measured: Tuple[float, ...], counter: str) -> None:
        """One odometry message the controller must drop: wait until its counter moves."""
        before = getattr(self.controller, counter)
        self.driver.publish_odometry(t_ns, measured)
        spin_until(self.rig.executor, lambda: getattr(self.controller, counter) > before,
                   f'{counter} to count odometry {t_ns}')


# --- odometry the controller must not use ---------------------------------------------------

NAN = float('nan')


def test_nonfinite_and_stale_odometry_is_dropped_and_counted(rig):
    under_test = ControllerUnderTest(rig)
    driver = under_test.driver
    stamp = under_test.stamp
    first = under_test.step(stamp(1), measured_at(1))
    assert (first['dropped_nonfinite'], first['dropped_stale']) == (0, 0)

    under_test.refused(stamp(2), (NAN, 0.395, -0.02, 0.045, 0.01), 'dropped_nonfinite')
    under_test.refused(stamp(3), (0.24, 0.395, -0.02, math.inf, 0.01), 'dropped_nonfinite')
    under_test.refused(stamp(4), (0.24, 0.395, NAN, 0.045, 0.01), 'dropped_nonfinite')  # yaw
    after_nonfinite = under_test.step(stamp(5), measured_at(5))
    assert after_nonfinite['t'] == stamp(5) * 1e-9
    assert (after_nonfinite['dropped_nonfinite'], after_nonfinite['dropped_stale']) == (3, 0)

    under_test.refused(stamp(5), measured_at(6), 'dropped_stale')  # equal to the last
    under_test.refused(stamp(3), measured_at(6), 'dropped_stale')  # older than the last
    after_stale = under_test.step(stamp(6), measured_at(6))
    assert after_stale['t'] == stamp(6) * 1e-9
    assert (after_stale['dropped_nonfinite'], after_stale['dropped_stale']) == (3, 2)

    spin_for(rig.executor, QUIET_S)
    assert len(driver.torques) == len(driver.states) == 3  # one per accepted message only
    assert [state['t'] for state in driver.states] == [stamp(k) * 1e-9 for k in (1, 5, 6)]
    assert all(map(math.isfinite, (value for torque in driver.torques for value in torque)))


# --- commands the plant must refuse ---------------------------------------------------------

class PlantDriver(Node):
    """Stands in for the controller: subscribes to odom, publishes wheel_torques."""

    def __init__(self, context: Any) -> None:
        super().__init__('plant_fault_driver', context=context)
        self.odometry: List[Tuple[float, ...]] = []
        self.create_subscription(Odometry, '/odom',
                                 lambda msg: self.odometry.append(read_odometry(msg)), RELIABLE)
        self.torque_pub = self.create_publisher(Float64MultiArray, '/wheel_torques', RELIABLE)

    def command(self, values: List[float]) -> None:
        self.torque_pub.publish(Float64MultiArray(data=values))


@pytest.mark.parametrize('bad', [
    pytest.param([1.0], id='one-value'),
    pytest.param([1.0, 2.0, 3.0], id='three-values'),
    pytest.param([], id='empty'),
    pytest.param([NAN, 0.0], id='nan'),
    pytest.param([0.0, math.inf], id='inf'),
    pytest.param([-math.inf, math.inf], id='both-inf'),
])
def test_plant_refuses_a_bad_torque_command_and_keeps_waiting(rig, bad):
    plant = rig.add(PlantNode(context=rig.context))
    driver = rig.add(PlantDriver(rig.context))
    spin_until(rig.executor, lambda: len(driver.odometry) == 1, 'the lockstep plant to publish '
               'its first state')
    assert driver.odometry[0][0] == 0 and plant.steps == 0

    driver.command(bad)
    driver.command(bad)
    spin_until(rig.executor, lambda: plant.refused_commands == 2, lambda: (
        f'the plant to refuse {bad} twice ({plant.refused_commands} refused)'))
    spin_for(rig.executor, QUIET_S)
    assert plant.steps == 0 and plant.plant.t_ns == 0  # no step taken
    # still waiting for the reply to t = 0 (the state may have been sent again meanwhile)
    assert {odometry[0] for odometry in driver.odometry} == {0}

    driver.command([0.5, -0.5])  # a valid reply is still taken as the reply to t = 0
    spin_until(rig.executor, lambda: driver.odometry[-1][0] != 0, 'the next state')
    assert driver.odometry[-1][0] == PERIOD_NS
    assert plant.steps == 1 and plant.refused_commands == 2
    assert plant.plant.applied_torque == (0.5, -0.5)


def test_a_diverging_simulated_plant_stops_with_an_error(rig):
    """A torque the RK4 cannot follow (1e300 N·m: the state overflows) ends the plant.

    It ends with a SimulationError naming the torque and the parameter that bounds it, not NaN
    odometry or a math domain error from deep in the integrator.
    """
    plant = rig.add(PlantNode(context=rig.context))
    driver = rig.add(PlantDriver(rig.context))
    spin_until(rig.executor, lambda: len(driver.odometry) == 1, 'the first state')
    before = plant.plant.state
    driver.command([1e300, -1e300])
    with pytest.raises(SimulationError, match=r'1e\+300.*plant_node\.torque_limit_nm'):
        spin_until(rig.executor, lambda: False, 'the plant to refuse to go on', timeout_s=10.0)
    assert plant.plant.state == before and plant.plant.t_ns == 0  # nothing half-integrated
    assert all(math.isfinite(value) for odometry in driver.odometry for value in odometry)


# --- parameters changed at run time ---------------------------------------------------------

BAD_LIVE = [
    pytest.param(Parameter('gains.C1', value=-1.0), 'gains.C1', id='C1-out-of-range'),
    pytest.param(Parameter('gains.C1', value=0.0), 'gains.C1', id='C1-zero'),
    pytest.param(Parameter('gains.Q', value=[15.0]), 'gains.Q', id='Q-one-value'),
    pytest.param(Parameter('switching', value='bang'), 'switching', id='switching-unknown'),
    # rclpy's own type check: its reason names the type, not the parameter (one result
    # per parameter says which)
    pytest.param(Parameter('gains.C1', value='fast'), 'Type.DOUBLE', id='C1-a-string'),
    pytest.param(Parameter('control_rate_hz', value=50.0), 'control_rate_hz', id='read-only'),
]


@pytest.mark.parametrize('parameter, name', BAD_LIVE)
def test_bad_live_parameter_is_refused_with_a_reason(rig, parameter, name):
    controller = rig.add(ControllerNode(context=rig.context))
    before = controller.config
    old = controller.get_parameter(parameter.name).value
    (result,) = controller.set_parameters([parameter])
    assert result.successful is False
    assert name in result.reason, result.reason
    assert controller.get_parameter(parameter.name).value == old
    assert controller.config is before


def test_bad_parameter_is_refused_through_the_set_parameters_service(rig):
    controller = rig.add(ControllerNode(context=rig.context))
    client_node = rig.add(Node('parameter_client', context=rig.context))
    client = client_node.create_client(SetParameters, '/controller_node/set_parameters')
    spin_until(rig.executor, client.service_is_ready, 'the ~/set_parameters service')
    request = SetParameters.Request(parameters=[
        Parameter('gains.C1', value=-1.0).to_parameter_msg(),
        Parameter('gains.C2', value=20.0).to_parameter_msg()])
    future = client.call_async(request)
    spin_until(rig.executor, future.done, 'the ~/set_parameters response')
    first, second = future.result().results
    assert first.successful is False and 'gains.C1' in first.reason, first.reason
    assert second.successful is True  # set_parameters is one change per parameter
    assert controller.get_parameter('gains.C1').value == 10.0
    assert controller.config.gains.C1 == 10.0 and controller.config.gains.C2 == 20.0


def test_a_valid_live_gain_change_acts_from_the_next_step(rig):
    """Two controllers on the same input; C1 := 12 on one of them after the first step.

    Before the change the torques agree; from the next step on they differ, and each is the
    pure ``control_step`` with its own C1 on that input (the same integral history).
    """
    t0_ns = time.time_ns()
    unchanged = ControllerUnderTest(rig, namespace='c10', t0_ns=t0_ns)
    changed = ControllerUnderTest(rig, namespace='c12', t0_ns=t0_ns)
    config_10 = unchanged.controller.config
    assert config_10.gains.C1 == 10.0
    config_12 = dataclasses.replace(config_10, gains=dataclasses.replace(config_10.gains,
                                                                         C1=12.0))
    replicas = {'c10': ControllerState(), 'c12': ControllerState()}

    def replay(name: str, config: Any, msg: Odometry) -> Tuple[float, float]:
        t_ns, x, y, phi, v, omega = read_odometry(msg)
        reference = carry_forward(REFERENCE, (t_ns - changed.reference_ns) / 1e9)
        output = control_step(replicas[name], config, t_ns * 1e-9,
                              Measurement(x, y, phi, v, omega), reference)
        return output.tau_r, output.tau_l

    k = 1
    unchanged.step(unchanged.stamp(k), measured_at(k))
    changed.step(changed.stamp(k), measured_at(k))
    assert unchanged.driver.torques[-1] == changed.driver.torques[-1]
    assert unchanged.driver.torques[-1] == pytest.approx(
        replay('c10', config_10, unchanged.driver.sent[-1]), rel=1e-12, abs=1e-12)
    assert changed.driver.torques[-1] == pytest.approx(
        replay('c12', config_10, changed.driver.sent[-1]), rel=1e-12, abs=1e-12)

    (result,) = changed.controller.set_parameters([Parameter('gains.C1', value=12.0)])
    assert result.successful, result.reason
    assert changed.controller.get_parameter('gains.C1').value == 12.0

    for k in (2, 3):
        unchanged.step(unchanged.stamp(k), measured_at(k))
        changed.step(changed.stamp(k), measured_at(k))
        torque_10, torque_12 = unchanged.driver.torques[-1], changed.driver.torques[-1]
        assert torque_10 == pytest.approx(replay('c10', config_10, unchanged.driver.sent[-1]),
                                          rel=1e-12, abs=1e-12)
        assert torque_12 == pytest.approx(replay('c12', config_12, changed.driver.sent[-1]),
                                          rel=1e-12, abs=1e-12)
        assert abs(torque_12[0] - torque_10[0]) > 1e-3 or abs(torque_12[1] - torque_10[1]) > 1e-3


@pytest.mark.parametrize('when', [
    'at-start',
    'live',
])
def test_sim_time_makes_auto_sync_wait_for_the_matching_reference(rig, when):
    """``reference_sync: auto`` is ``exact`` under sim time.

    Odometry without a reference of its stamp waits (here up to reference_timeout_s = 60 s)
    and is answered once it comes.
    """
    overrides = (LONG_TIMEOUT, Parameter('reference_timeout_s', value=60.0))
    if when == 'at-start':
        overrides += (Parameter('use_sim_time', value=True),)
    under_test = ControllerUnderTest(rig, overrides=overrides)
    controller, driver = under_test.controller, under_test.driver
    if when == 'live':
        (result,) = controller.set_parameters([Parameter('use_sim_time', value=True)])
        assert result.successful, result.reason
    assert controller.get_parameter('use_sim_time').value is True
    under_test.step(under_test.stamp(1), measured_at(1))  # its reference is there

    driver.publish_odometry(under_test.stamp(2), measured_at(2))
    spin_for(rig.executor, QUIET_S)
    assert len(driver.states) == 1, 'answered without the reference of its stamp'
    driver.publish_reference(under_test.stamp(2), carry_forward(REFERENCE, 0.01))
    spin_until(rig.executor, lambda: len(driver.states) == 2, 'the answer once R(t2) came')
    assert driver.states[-1]['t'] == under_test.stamp(2) * 1e-9


def test_exact_sync_under_a_stalled_reference_stream_still_falls_back(rig):
    """Exact sync under a stalled reference stream still falls back to the latest reference.

    With the references stopped and odometry every 50 ms (well under reference_timeout_s =
    0.2 s), each new message replaces the one waiting (counted stale) without restarting the
    wait, so reference_timeout_s after the first began to wait the newest is answered against
    the latest reference carried forward.
    """
    overrides = (LONG_TIMEOUT, Parameter('use_sim_time', value=True),
                 Parameter('reference_timeout_s', value=0.2))
    under_test = ControllerUnderTest(rig, overrides=overrides)
    driver, stamp = under_test.driver, under_test.stamp
    under_test.step(stamp(1), measured_at(1))  # its reference is there; none after it
    k = 1
    while len(driver.states) == 1 and k < 60:  # 3 s of odometry at most
        k += 1
        driver.publish_odometry(stamp(k), measured_at(k))
        spin_for(rig.executor, 0.05)
    assert len(driver.states) == 2, f'no answer to {k - 1} odometry messages without a reference'
    answer = driver.states[-1]
    answered = round((answer['t'] * 1e9 - under_test.t0_ns) / PERIOD_NS)  # t: float seconds
    assert 2 < answered <= k, f'answered stamp {answered}: not a replacing message'
    assert answer['dropped_stale'] == answered - 2  # every message it replaced
    expected = tracking_error(*measured_at(answered)[:3], *carry_forward(
        REFERENCE, (stamp(answered) - under_test.reference_ns) * 1e-9)[:3])
    assert [answer['e1'], answer['e2'], answer['e3']] == pytest.approx(expected, abs=1e-12)


def test_odometry_waiting_at_an_odometry_timeout_is_never_computed(rig):
    """Exact sync: a message still waiting for its reference at an odometry timeout is dropped.

    Here reference_timeout_s (1 s) is above odom_timeout_s (0.3 s). The message's reference
    arriving afterwards computes nothing: no torque after the zero command, ~/active stays
    False.
    """
    overrides = (Parameter('odom_timeout_s', value=0.3), Parameter('use_sim_time', value=True),
                 Parameter('reference_timeout_s', value=1.0))
    under_test = ControllerUnderTest(rig, overrides=overrides)
    driver, stamp, controller = under_test.driver, under_test.stamp, under_test.controller
    under_test.step(stamp(1), measured_at(1))
    driver.publish_odometry(stamp(2), measured_at(2))  # no reference of its stamp
    spin_until(rig.executor, lambda: controller.odom_timeouts == 1, 'the odometry timeout')
    driver.publish_reference(stamp(2), carry_forward(REFERENCE, 0.01))
    spin_for(rig.executor, 1.5)  # past reference_timeout_s too
    assert driver.torques[1:] == [(0.0, 0.0)]
    assert len(driver.states) == 1 and controller.dropped_stale == 1
    assert driver.active == [True, False]


def test_a_waiting_odometry_message_is_never_computed_after_a_newer_one(rig):
    """Exact sync: a waiting odometry message is never computed after a newer one.

    Odometry t2 waits for R(t2); t3 comes with R(t3) and is computed; R(t2) arriving
    afterwards must not compute t2 (a step back in time, dt < 0 in the integral).
    """
    overrides = (LONG_TIMEOUT, Parameter('use_sim_time', value=True),
                 Parameter('reference_timeout_s', value=60.0))
    under_test = ControllerUnderTest(rig, overrides=overrides)
    driver, stamp = under_test.driver, under_test.stamp
    under_test.step(stamp(1), measured_at(1))
    driver.publish_odometry(stamp(2), measured_at(2))
    spin_for(rig.executor, QUIET_S)
    assert len(driver.states) == 1  # t2 waits
    driver.publish_reference(stamp(3), carry_forward(REFERENCE, 0.02))
    under_test.step(stamp(3), measured_at(3))
    driver.publish_reference(stamp(2), carry_forward(REFERENCE, 0.01))
    spin_for(rig.executor, QUIET_S)
    assert [state['t'] for state in driver.states] == [stamp(1) * 1e-9, stamp(3) * 1e-9]
    assert under_test.controller.dropped_stale == 1


def test_a_live_odom_qos_change_subscribes_again_and_keeps_what_waits(rig):
    """``odom_qos``: auto is best effort on wall time (extrapolate), reliable under exact sync.

    A live change makes a new reader first and takes what waits in the old one, so a message
    published just before the change is still answered.
    """
    under_test = ControllerUnderTest(rig)
    controller, driver, stamp = under_test.controller, under_test.driver, under_test.stamp
    reliability = lambda: controller._odom_sub.qos_profile.reliability  # noqa: E731
    assert reliability() == ReliabilityPolicy.BEST_EFFORT
    under_test.step(stamp(1), measured_at(1))

    driver.publish_odometry(stamp(2), measured_at(2))  # waits in the best-effort reader
    (result,) = controller.set_parameters([Parameter('odom_qos', value='reliable')])
    assert result.successful, result.reason
    assert reliability() == ReliabilityPolicy.RELIABLE
    spin_until(rig.executor, lambda: len(driver.states) == 2, 'the answer to odometry 2')
    under_test.step(stamp(3), measured_at(3))  # through the new reader
    (result,) = controller.set_parameters([Parameter('odom_qos', value='auto')])
    assert result.successful and reliability() == ReliabilityPolicy.BEST_EFFORT
    (result,) = controller.set_parameters([Parameter('odom_qos', value='fast')])
    assert not result.successful and 'odom_qos' in result.reason
    under_test.step(stamp(4), measured_at(4))
    assert [state['t'] for state in driver.states] == [stamp(k) * 1e-9 for k in (1, 2, 3, 4)]
    assert controller.dropped_stale == 0


# --- odometry timeout -----------------------------------------------------------------------

def test_odometry_timeout_sends_one_zero_command_then_restarts_the_integral(rig):
    under_test = ControllerUnderTest(rig, overrides=(Parameter('odom_timeout_s', value=0.2),))
    controller, driver, executor = under_test.controller, under_test.driver, rig.executor
    stamp = under_test.stamp
    state: Dict[str, float] = {}
    for k in range(1, 11):  # lockstep-paced: no gap near 0.2 s
        state = under_test.step(stamp(k), measured_at(k))
    assert controller.odom_timeouts == 0 and state['odom_timeouts'] == 0
    assert abs(state['s1'] - state['e_v1']) > 1e-6  # the integral is not zero
    answered = len(driver.torques)

    spin_until(executor, lambda: controller.odom_timeouts == 1, 'the odometry timeout')
    spin_for(executor, 5 * 0.2)  # long enough for a second zero command, were there one
    assert controller.odom_timeouts == 1
    assert driver.torques[answered:] == [(0.0, 0.0)]  # exactly one zero-torque command
    assert len(driver.states) == 10  # and no step computed

    back = under_test.step(stamp(200), measured_at(200))
    assert back['odom_timeouts'] == 1
    assert back['s1'] == back['e_v1'] and back['s2'] == back['e_v2']  # integral from zero
    assert all(map(math.isfinite, driver.torques[-1]))
    again = under_test.step(stamp(201), measured_at(201))
    assert again['s1'] != again['e_v1'] and again['odom_timeouts'] == 1
    # ~/active: True from the first step, False at the timeout, True once odometry is back
    spin_until(executor, lambda: len(driver.active) >= 3, lambda: f'~/active {driver.active}')
    assert driver.active == [True, False, True]
