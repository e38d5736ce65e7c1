# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Everything off the robot: simulated plant, runners, bags, analysis, sweeps and the CLI.

Depends on ``twmr_control``, never the reverse. ``rclpy`` is imported only in ``ros`` and the
bag nodes (``bag.recorder_node``, ``bag.player_node``).
"""
