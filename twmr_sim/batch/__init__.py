# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch engine (pure): many variants of a scenario simulated together as arrays.

``engine`` groups variants by ``batch_key`` and runs the array loop, ``stacking`` turns the
variants' parameters into one set of (N,) arrays, ``plant`` advances the stacked plant
(``kernels``: the numba-compiled lane loop, when available) and ``online_metrics`` folds the
samples into each variant's metrics without keeping a time series.
"""
