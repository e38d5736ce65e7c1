# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The recorder's parameters and default topics (no rclpy; ``recorder_node`` declares them)."""
from __future__ import annotations

from twmr_control.core.schema import Param, Schema
from twmr_sim.bag.writer import (
    CHUNK_SIZE_RANGE,
    FLUSH_PERIOD_RANGE,
    MAX_BAG_DURATION,
    MAX_BAG_SIZE,
    WriterOptions,
)

__all__ = ['DEFAULT_TOPICS', 'NODE_NAME', 'SCHEMA']

#: The node's default name.
NODE_NAME = 'recorder'

#: Topics recorded by default, resolved against the recorder's namespace.
DEFAULT_TOPICS = (
    'odom',
    'ground_truth',
    'joint_states',
    'reference',
    'reference_accel',
    'path',
    'path_node/goal',
    'wheel_torques',
    'cmd_vel',
    'controller_node/state',
    'controller_node/active',
    'controller_node/goal_reached',
    '/clock',
    '/parameter_events',
    '/rosout',
)

_WRITER_DEFAULTS = WriterOptions()

#: The recorder's parameters, all read-only.
SCHEMA = Schema(NODE_NAME, [
    Param('output', 'string', '',
          'Bag directory to create (must not exist); empty: rosbag2_<date>-<time>',
          read_only=True),
    Param('topics', 'string_array', [], 'Topics to record; empty: the default list',
          read_only=True),
    Param('all_topics', 'bool', False,
          'Record every topic with a publisher, also those appearing later', read_only=True),
    Param('max_bag_size', 'integer', _WRITER_DEFAULTS.max_bag_size,
          'Split to a new .mcap file at this size [bytes]; 0: never',
          low=0, high=MAX_BAG_SIZE, read_only=True),
    Param('max_bag_duration', 'double', _WRITER_DEFAULTS.max_bag_duration,
          'Split to a new .mcap file after this much message time [s]; 0: never',
          low=0.0, high=MAX_BAG_DURATION, read_only=True),
    Param('flush_period', 'double', _WRITER_DEFAULTS.flush_period,
          'Longest time a received message stays unwritten [s]',
          low=FLUSH_PERIOD_RANGE[0], high=FLUSH_PERIOD_RANGE[1], read_only=True),
    Param('chunk_size', 'integer', _WRITER_DEFAULTS.chunk_size,
          'Write a chunk when it reaches this size [bytes]',
          low=CHUNK_SIZE_RANGE[0], high=CHUNK_SIZE_RANGE[1], read_only=True),
    Param('queue_depth', 'integer', 1000, 'Subscription history depth [messages]',
          low=1, high=1_000_000, read_only=True),
    Param('discovery_period', 'double', 0.5, 'Graph re-scan period [s] (wall time)',
          low=0.01, high=60.0, read_only=True),
])
