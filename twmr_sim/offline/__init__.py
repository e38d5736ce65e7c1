# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Runs without ROS (pure): scenarios, the offline runner, metrics and run outputs."""
