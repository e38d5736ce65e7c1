# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Analysis of runs: report, replay check, scenario comparison, benchmarks."""
