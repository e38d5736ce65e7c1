# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""twmr_control: reference trajectory, kinematic controller and integral sliding mode control.

Pure modules (no rclpy): ``trajectory``, ``tracking``, ``controller``. ROS modules:
``path_node`` and ``controller_node``.
"""
