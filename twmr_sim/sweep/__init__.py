# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Monte Carlo sweeps of a scenario (``twmr sweep``; the command itself is in ``twmr_sim.cli``).

``spec`` reads and validates a sweep spec (``config/sweeps/*.yaml``), ``distributions`` holds
the uniform, loguniform, normal and choice draws (variant i's value of parameter K depends
only on (seed, K, i)), ``overrides`` applies dotted ``NODE.PARAM`` values and writes them back
as ``--set`` text, ``engines`` runs the variants in chunks through ``twmr_sim.batch`` in this
process, a local process pool or on Dask, ``summary`` and ``outputs`` write the quantiles and
files, and ``throughput`` measures the sweep for ``twmr bench``.
"""
