# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""What every node shares: QoS profiles, parameter declaration from one table, and ``main()``."""
from __future__ import annotations

from dataclasses import dataclass
import signal
import sys
from typing import Any, Callable, List, Mapping, Optional, Sequence, Tuple

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from twmr_control.core.errors import TwmrError
from twmr_control.core.parameters import (
    Flat,
    node_parameters,
    read_parameter_file,
    paper_config_path,
)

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
        extra = {} if self._events else {
            'event_callbacks': PublisherEventCallbacks(use_default_callbacks=False)}
        return self.create_publisher(msg_type, topic, qos, **extra)

    def subscription(self, msg_type: Any, topic: str, callback: Any, qos: Any) -> Any:
        extra = {} if self._events else {
            'event_callbacks': SubscriptionEventCallbacks(use_default_callbacks=False)}
        return self.create_subscription(msg_type, topic, callback, qos, **extra)


# ---------------------------------------------------------------- parameters


@dataclass(frozen=True)
class ParamInfo:
    """How a parameter is declared: description, optional [low, high] range, read-only."""

    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = False


def _info_for(name: str, table: Mapping[str, ParamInfo]) -> ParamInfo:
    if name in table:
        return table[name]
    for key, info in table.items():  # 'robot.*' style groups
        if key.endswith('.*') and name.startswith(key[:-1]):
            return info
    return ParamInfo(name)


def descriptor(description: str, kind: Optional[int] = None, *,
               float_range: Optional[Tuple[float, float]] = None,
               int_range: Optional[Tuple[int, int]] = None,
               read_only: bool = False) -> ParameterDescriptor:
    """A ParameterDescriptor with an optional closed range (step 0: no grid)."""
    result = ParameterDescriptor(description=description, read_only=read_only)
    if kind is not None:
        result.type = kind
    if float_range is not None:
        result.floating_point_range = [FloatingPointRange(
            from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if int_range is not None:
        result.integer_range = [IntegerRange(
            from_value=int(int_range[0]), to_value=int(int_range[1]), step=0)]
    return result


def _descriptor(name: str, value: Any, info: ParamInfo) -> ParameterDescriptor:
    bounds = None if info.low is None else (info.low, info.high)
    is_int = isinstance(value, int) and not isinstance(value, bool)
    return descriptor(info.description, read_only=info.read_only,
                      float_range=bounds if isinstance(value, float) else None,
                      int_range=bounds if is_int else None)  # type: ignore[arg-type]


def packaged_defaults(node_name: str, extra: Mapping[str, Any]) -> Flat:
    """A node's defaults: its section (and ``/**``) of the installed config/paper.yaml,
    plus the node-only parameters in ``extra`` (not paper numbers)."""
    flat = dict(extra)
    flat.update(node_parameters(read_parameter_file(paper_config_path()), node_name))
    flat.pop('use_sim_time', None)  # rclpy declares it itself
    return flat


def declare_all(node: Node, defaults: Mapping[str, Any],
                table: Mapping[str, ParamInfo]) -> Flat:
    """Declare every parameter (with descriptor) and return the values in force.

    Raises TwmrError with a one-line reason when an override from ``--params-file`` or
    ``-p`` has the wrong type or is out of range.
    """
    for name, value in defaults.items():
        info = _info_for(name, table)
        try:
            node.declare_parameter(name, value, _descriptor(name, value, info))
        except InvalidParameterTypeException:
            kind = type(value).__name__ if not isinstance(value, list) else 'array'
            raise TwmrError(f'{node.get_name()}.{name}: expected a {kind} like {value!r}') \
                from None
        except (InvalidParameterValueException, ParameterException) as exc:
            raise TwmrError(f'{node.get_name()}.{name}: {exc}'.splitlines()[0]) from None
    # rclpy ignores overrides nobody declares; a typo in a parameter file must not pass.
    unknown = sorted(set(getattr(node, '_parameter_overrides', {})) - set(defaults)
                     - {'use_sim_time', 'start_type_description_service'})
    if unknown:
        raise TwmrError(f'{node.get_name()}: unknown parameter(s) {", ".join(unknown)}')
    return current_values(node, defaults)


def current_values(node: Node, names: Sequence[str],
                   changes: Sequence[Parameter] = ()) -> Flat:
    """The declared values, with ``changes`` (a pending set-parameters request) applied."""
    flat = {name: node.get_parameter(name).value for name in names}
    for parameter in changes:
        flat[parameter.name] = parameter.value
    return flat


def refuse(reason: str) -> SetParametersResult:
    return SetParametersResult(successful=False, reason=reason)


ACCEPT = SetParametersResult(successful=True)

# ---------------------------------------------------------------- main()


class StopFlag:
    """A SIGINT/SIGTERM handler that only sets a flag: a loop checks ``is_set()`` and ends
    cleanly, so no exception lands in the middle of, say, a bag write."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: Any) -> None:
        self.requested = True

    def is_set(self) -> bool:
        return self.requested



def run_node(factory: Callable[[], Node], args: Optional[List[str]] = None) -> int:
    """init → build node → spin → clean shutdown; exit 0 on SIGINT/SIGTERM, 1 on bad
    arguments or parameters, or a ``TwmrError`` while spinning (one line on stderr, no
    traceback).

    SIGINT and SIGTERM only set a flag (rclpy's own handler, chained after it, wakes the
    executor and shuts the context down), so no KeyboardInterrupt lands in the middle of a
    callback; a publish that fails because the context went down during shutdown is not
    an error.
    """
    stop = StopFlag()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop)
    try:
        rclpy.init(args=sys.argv if args is None else args)
    except RCLError as exc:  # e.g. a missing --params-file or a malformed -p rule
        print(f'error: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 1
    node: Optional[Node] = None
    try:
        try:
            node = factory()
        except TwmrError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 1
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            while not stop.is_set() and rclpy.ok():
                executor.spin_once()
        finally:
            executor.shutdown()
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
