# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The batch engine (pure): many variants of a scenario simulated together.

``engine`` groups variants by ``batch_key`` and runs each chunk through the compiled kernel
(``compiled``: packing and slices; ``lanes`` and ``fault_lanes``: the kernel's source;
``kernels``: numba) or, without numba, the numpy loop (``stacking`` turns the variants'
parameters into one set of (N,) arrays, ``plant`` advances the stacked plant);
``online_metrics`` folds the samples into each variant's metrics without keeping a time
series.
"""
