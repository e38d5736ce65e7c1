# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The thin ROS part: node plumbing, message conversions, ``controller_node`` and ``path_node``."""

# The executors a node executable or ``twmr run`` spins on, the default first (defined here,
# without rclpy, so that a command line can offer them without importing ROS).
EXECUTORS = ('events', 'single')
