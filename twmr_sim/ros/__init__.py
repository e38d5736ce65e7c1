# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The simulation on ROS: ``plant_node`` and the in-process graph of ``twmr run``."""
