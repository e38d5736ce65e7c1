# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The thin ROS part: node plumbing, message conversions, ``controller_node`` and ``path_node``."""
