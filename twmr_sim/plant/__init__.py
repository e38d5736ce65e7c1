# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The simulated robot (pure): dynamics, RK4, disturbances, odometry faults, watchdog."""
