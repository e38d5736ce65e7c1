# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""What every node shares: QoS profiles, parameter declaration from one table, and ``main()``."""
from __future__ import annotations

import argparse
import functools
import math
import signal
import sys
from typing import Any, Callable, Mapping, Optional, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from twmr_control.core.errors import ParameterError, TwmrError
from twmr_control.core.parameters import (
    Flat,
    node_parameters,
    paper_config_path,
    read_parameter_file,
)
from twmr_control.core.schema import FROM_CONFIG, IMPLICIT, Param, Schema
from twmr_control.ros import EXECUTORS

RCLError = rclpy_implementation.RCLError

# ---------------------------------------------------------------- nodes

# The contract topics' QoS. Reliable with a deep writer history, so that a slow reader in
# another process (a recorder, an analysis node) has 100 messages of slack before a
# keep-last writer overwrites what it has not acknowledged. ``reference`` is also
# transient local, so a controller that starts late gets the current reference at once.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# What a control loop reads where no message has to be answered (a free-running plant's
# commands, a wall-time controller's odometry; a lockstep loop reads reliably, as the plant
# waits for the answer to every state), from a stream that also has other readers: best
# effort, so never a retransmission (compatible with the reliable writers above, whose
# recorders still get every message). For a loop an old sample is worse than none: a
# reliable reader holds every newer sample behind a lost one until the writer's next
# heartbeat (0.29 s measured after a network cut; Fast DDS's period is 3 s) and then delivers
# the writer's backlog in one burst (a second of a robot that has stood still). A short queue
# still takes samples that arrive together (network jitter) one by one. A lost sample is
# covered by the timeouts: the controller's odometry timeout, the motor driver's watchdog.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.BEST_EFFORT)


class TwmrNode(Node):
    """A node whose endpoints can go without rclpy's default QoS-event handlers.

    The defaults warn about incompatible QoS, which a user wiring a real robot wants, but
    each handler is one more waitable that a SingleThreadedExecutor rebuilds into its wait
    set on every wake-up: the in-process graph, whose endpoints are known to match, runs
    about 1.6× faster without them (``qos_event_warnings=False``).
    """

    def __init__(self, name: str, *, qos_event_warnings: bool = True, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self._events = qos_event_warnings

    def publisher(self, msg_type: Any, topic: str, qos: Any) -> Any:
        """``create_publisher``, without the default QoS-event handlers when so built."""
        extra = {} if self._events else {
            'event_callbacks': PublisherEventCallbacks(use_default_callbacks=False)}
        return self.create_publisher(msg_type, topic, qos, **extra)

    def subscription(self, msg_type: Any, topic: str, callback: Any, qos: Any) -> Any:
        """``create_subscription``, without the default QoS-event handlers when so built."""
        extra = {} if self._events else {
            'event_callbacks': SubscriptionEventCallbacks(use_default_callbacks=False)}
        return self.create_subscription(msg_type, topic, callback, qos, **extra)


# ---------------------------------------------------------------- parameters

_ROS_TYPES = {
    'double': ParameterType.PARAMETER_DOUBLE, 'integer': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL, 'string': ParameterType.PARAMETER_STRING,
    'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'string_array': ParameterType.PARAMETER_STRING_ARRAY,
}
_EMPTY_ARRAYS = {'double_array': Parameter.Type.DOUBLE_ARRAY,
                 'string_array': Parameter.Type.STRING_ARRAY}
_INT64 = 2 ** 63 - 1


def param_descriptor(param: Param) -> ParameterDescriptor:
    """The ParameterDescriptor of a schema entry: type, description, read-only, range.

    A range is closed (ROS has no open bound, the schema's check refuses ``low`` itself when
    ``low_open``) and has step 0 (no grid); a missing side is unbounded.
    """
    text = param.description
    if param.choices:
        text += ' (' + ' | '.join(param.choices) + ')'
    result = ParameterDescriptor(description=text, read_only=param.read_only,
                                 type=_ROS_TYPES[param.type])
    if param.low is None and param.high is None:
        return result
    if param.type in ('double', 'double_array'):
        result.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if param.low is None else float(param.low),
            to_value=math.inf if param.high is None else float(param.high), step=0.0)]
    elif param.type == 'integer':
        result.integer_range = [IntegerRange(
            from_value=-_INT64 if param.low is None else int(param.low),
            to_value=_INT64 if param.high is None else int(param.high), step=0)]
    return result


def packaged_config(schema: Schema) -> Flat:
    """The node's section (with ``/**``) of the installed config/paper.yaml.

    Read only when the schema has ``FROM_CONFIG`` defaults.
    """
    if all(param.default is not FROM_CONFIG for param in schema):
        return {}
    return node_parameters(read_parameter_file(paper_config_path()), schema.node)


def declare_schema(node: Node, schema: Schema,
                   defaults: Optional[Mapping[str, Any]] = None) -> Flat:
    """Declare every parameter of ``schema`` with its descriptor; return the checked values.

    Args:
        node: The node, whose ``--params-file`` and ``-p`` overrides apply.
        schema: The node's parameters.
        defaults: Defaults that replace the schema's (e.g. a constructor's arguments).

    Returns:
        Every parameter's value in force, checked by ``schema.check``.

    Raises:
        ParameterError: ``NODE.NAME: expected X, got Y`` for an override of the wrong type
            or out of range, or an override of a parameter the node does not have.
    """
    prefix = node.get_name()
    values = schema.defaults(packaged_config(schema))
    values.update(defaults or {})
    # rclpy keeps the overrides nobody declares to itself: a typo must not pass silently
    overrides = getattr(node, '_parameter_overrides', {})
    for param in schema:
        value = values[param.name]
        initial = _EMPTY_ARRAYS[param.type] if param.type in _EMPTY_ARRAYS and not value \
            else value
        try:
            node.declare_parameter(param.name, initial, param_descriptor(param))
        except (InvalidParameterTypeException, InvalidParameterValueException,
                ParameterException) as exc:
            given = overrides.get(param.name)
            if given is not None:
                param.check(given.value, prefix)  # raises in the project's own words
            raise ParameterError(f'{prefix}.{param.name}: {exc}'.splitlines()[0]) from None
    unknown = sorted(set(overrides) - set(schema.names) - IMPLICIT)
    if unknown:
        raise ParameterError(f'{prefix}: expected parameters of {schema.node}, got unknown '
                             f'parameter(s) {", ".join(unknown)}')
    return schema.check(current_values(node, schema.names), prefix)


def current_values(node: Node, names: Sequence[str],
                   changes: Sequence[Parameter] = ()) -> Flat:
    """The declared values, with ``changes`` (a pending set-parameters request) applied.

    An array declared empty (by its type alone, as rclpy requires) reads as ``[]``.
    """
    flat = {}
    for name in names:
        try:
            flat[name] = node.get_parameter(name).value
        except ParameterUninitializedException:
            flat[name] = []
    for parameter in changes:
        flat[parameter.name] = parameter.value
    return flat


def refuse(reason: str) -> SetParametersResult:
    """A refused set-parameters request, with the reason the caller sees."""
    return SetParametersResult(successful=False, reason=reason)


ACCEPT = SetParametersResult(successful=True)

# ---------------------------------------------------------------- main()


class StopFlag:
    """A SIGINT/SIGTERM handler that only sets a flag.

    A loop checks ``is_set()`` and ends cleanly, so no exception lands in the middle of, say,
    a bag write.
    """

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: Any) -> None:
        """The signal handler: set the flag."""
        self.requested = True

    def is_set(self) -> bool:
        """Whether a stop was asked for."""
        return self.requested



# An EventsExecutor can miss the wake-up of a message queued before it waits; a bounded wait
# makes it look again. Bounded waits also let a loop check its stop flag.
SPIN_TIMEOUT_S = 0.5


def make_executor(kind: str, context: Any) -> Any:
    """An rclpy executor: ``events`` (rclpy's EventsExecutor) or ``single``.

    Args:
        kind: One of ``EXECUTORS``.
        context: The rclpy context it serves.

    Raises:
        ParameterError: ``kind`` is not one of ``EXECUTORS``.
    """
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    raise ParameterError(f'--executor: expected one of {", ".join(EXECUTORS)}, got {kind!r}')


def spin(node: Node, stop: StopFlag, executor: str = EXECUTORS[0]) -> None:
    """Spin ``node`` until ``stop`` or shutdown.

    Args:
        node: The node.
        stop: Checked at least every ``SPIN_TIMEOUT_S``.
        executor: One of ``EXECUTORS``.
    """
    spinner = make_executor(executor, node.context)
    spinner.add_node(node)
    try:
        while not stop.is_set() and node.context.ok():
            spinner.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    finally:
        spinner.shutdown()


def _executor_argument(args: Sequence[str]) -> str:
    """``--executor KIND`` among the non-ROS arguments (default: the first of EXECUTORS)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument('--executor', default=EXECUTORS[0])
    known, _ = parser.parse_known_args(list(args)[1:])
    kind = str(known.executor)
    if kind not in EXECUTORS:
        raise ParameterError(f'--executor: expected one of {", ".join(EXECUTORS)}, got '
                             f'{kind!r}')
    return kind


def run_node(factory: Callable[[], Node], args: Optional[Sequence[str]] = None,
             run: Optional[Callable[[Node, StopFlag], None]] = None) -> int:
    """The ``main()`` of every node executable: init, build the node, run it, shut down.

    Args:
        factory: Builds the node; a ``TwmrError`` (bad parameters) ends with exit code 1.
        args: Command-line arguments (default: ``sys.argv``), ``--ros-args`` included;
            ``--executor single`` (before ``--ros-args``) spins on a SingleThreadedExecutor
            instead of the default EventsExecutor.
        run: What the process does with the node, until ``stop`` is set (default: spin).

    Returns:
        0 on a normal end, SIGINT or SIGTERM; 1 with one line on stderr for bad arguments
        or parameters, or a ``TwmrError`` while running (no traceback).

    SIGINT and SIGTERM only set a flag (rclpy's own handler, chained after it, wakes the
    executor and shuts the context down), so no KeyboardInterrupt lands in the middle of a
    callback; a publish that fails because the context went down during shutdown is not
    an error.
    """
    stop = StopFlag()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop)
    argv = sys.argv if args is None else list(args)
    try:
        rclpy.init(args=argv)
        executor = _executor_argument(remove_ros_args(argv))
    except RCLError as exc:  # e.g. a missing --params-file or a malformed -p rule
        print(f'error: {str(exc).splitlines()[0]}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    if run is None:
        run = functools.partial(spin, executor=executor)
    node: Optional[Node] = None
    try:
        try:
            node = factory()
        except TwmrError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 1
        run(node, stop)
    except TwmrError as exc:  # e.g. a simulated plant whose state left the finite numbers
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok() and not stop.is_set():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
