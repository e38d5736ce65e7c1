# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Test-session set-up shared by every test module.

DDS isolation: each pytest session takes a ROS domain id of its own (held by an exclusive
file lock for the session, so parallel runs on one machine never share one) and keeps
discovery on localhost. Child processes started by tests inherit the same environment.
"""
from __future__ import annotations

import atexit
import fcntl
import os
from pathlib import Path
import tempfile

import pytest

PROJECT_ROOT = Path(__file__).resolve().parents[1]
FIXTURES = PROJECT_ROOT.parent / 'shared' / 'fixtures' / 'rosbag2'
PAPER_CONFIG = PROJECT_ROOT / 'config' / 'paper.yaml'

_domain_lock = None


def _claim_domain_id() -> int:
    """Lock the first free ROS domain id in 1..100 for this process's lifetime."""
    global _domain_lock
    lock_dir = Path(tempfile.gettempdir()) / 'twmr-ros-domains'
    lock_dir.mkdir(exist_ok=True)
    start = os.getpid() % 100
    for offset in range(100):
        domain = 1 + (start + offset) % 100
        handle = open(lock_dir / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _domain_lock = handle
        atexit.register(handle.close)  # the lock is held for the whole session
        return domain
    raise RuntimeError('no free ROS domain id in 1..100 for this test session')


os.environ['ROS_DOMAIN_ID'] = str(_claim_domain_id())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='twmr-roslog-')
os.environ.setdefault('MPLBACKEND', 'Agg')


@pytest.fixture
def ros_context():
    """A fresh rclpy context, initialised for one test and shut down after it."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def fixtures_dir() -> Path:
    """The rosbag2-made bags shared beside the project (skips where the folder is absent)."""
    if not FIXTURES.is_dir():
        pytest.skip(f'rosbag2 fixture bags not found at {FIXTURES}')
    return FIXTURES
