# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""twmr_sim: the robot's rigid-body model and the simulation, recording and analysis tools.

Pure modules (no rclpy): ``robot``, ``dynamics``, ``disturbance``, ``plant``, ``odometry``,
``runner``, ``metrics``, ``scenario``, ``parameters``, ``batch``, ``sweep``, ``compare``.
ROS modules: ``plant_node``, ``graph``, ``ros_common``, ``report`` and the ``bag`` package;
``cli`` is the ``twmr`` command.
"""
