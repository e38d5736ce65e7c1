# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Gain tuning on Monte Carlo sweeps (``twmr tune``; the command itself is in ``twmr_sim.cli``).

``spec`` reads a tune spec (a sweep spec plus a ``tune`` section: bounds, sampler, trials,
cost), ``cost`` turns one sweep of a candidate into its robustness cost, ``study`` runs the
Optuna loop through the sweep engine (every trial on the same variants), and ``outputs``
writes the best parameters as a ROS 2 parameter file, the trials, the convergence figure and
the summary. Pure: no ROS.
"""
