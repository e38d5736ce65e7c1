# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch engine (pure): many variants of a scenario simulated together as arrays."""
