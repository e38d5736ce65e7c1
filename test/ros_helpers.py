# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Small helpers the node tests share: bounded spinning and reading ``~/state``."""
from __future__ import annotations

import time
from typing import Any, Callable, Dict, Sequence

import pytest
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from twmr_control.core.trajectory import ReferencePoint
from twmr_control.ros.controller_node import STATE_FIELDS

DEADLINE_S = 30.0
QUIET_S = 0.3  # a message that was going to come would have come by then
PERIOD_NS = 10_000_000
# A test driver's QoS: the contract topics' (deep, reliable) and the latched reference's.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# one reference, carried forward by the controller: R at t0, straight along x at 50 mm/s
REFERENCE = ReferencePoint(0.25, 0.40, 0.0, 0.05, 0.0)


def spin_until(executor: Executor, predicate: Callable[[], bool], what: Any,
               timeout_s: float = DEADLINE_S) -> None:
    """Spin until ``predicate()``; fail naming ``what`` (a string or a callable giving one)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out after {timeout_s:g} s waiting for '
                        f'{what() if callable(what) else what}')
        executor.spin_once(timeout_sec=0.02)


def spin_for(executor: Executor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)


def shut_down(executor: Executor, nodes: Sequence[Node]) -> None:
    """Shut the executor down, then destroy the nodes, newest first (even if it fails)."""
    try:
        executor.shutdown()
    finally:
        for node in reversed(nodes):
            node.destroy_node()


def state_of(msg: Float64MultiArray) -> Dict[str, float]:
    """~/state as a dict, by the field names the message carries."""
    fields = msg.layout.dim[0].label.split(',')
    assert tuple(fields) == STATE_FIELDS
    return dict(zip(fields, msg.data))
