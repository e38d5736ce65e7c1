# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""What a robot runs: reference trajectory, kinematic controller and integral sliding mode.

``core`` is pure Python and numpy (no rclpy); ``ros`` holds the two nodes and what every node
shares. Nothing here imports ``twmr_sim``.
"""
