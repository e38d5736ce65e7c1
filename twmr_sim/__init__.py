# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""twmr_sim: the robot's rigid-body model and the simulation, recording and analysis tools.

Pure modules (no rclpy): ``robot``, ``dynamics``, ``disturbance``, ``plant``, ``runner``,
``metrics``. ROS modules: ``plant_node``, ``graph`` and the ``bag`` package.
"""
