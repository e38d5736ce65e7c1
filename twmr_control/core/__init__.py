# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The ROS-free core: robot model, parameters, trajectory, tracking error and the control law.

Imports nothing from ROS and nothing from ``twmr_sim``.
"""
