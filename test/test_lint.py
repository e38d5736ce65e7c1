# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Lint inside the test command, as ament's flake8 / pep257 tests do.

ruff (pyflakes, pycodestyle, pydocstyle, import order) with ``.ci/ruff.toml`` on every
package and the tests; mypy ``--strict`` (configured in setup.cfg) on the two ROS-free cores.
"""
from __future__ import annotations

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
RUFF_PATHS = ('twmr_control', 'twmr_sim', 'test', 'setup.py')
# The ROS-free cores: what a robot runs, and the simulation's math.
MYPY_PATHS = ('twmr_control/core', 'twmr_sim/plant', 'twmr_sim/offline', 'twmr_sim/batch',
              'twmr_sim/sweep', 'twmr_sim/tune')


def run(*command: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', *command], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def test_ruff():
    done = run('ruff', 'check', '--config', '.ci/ruff.toml', '--no-cache', *RUFF_PATHS)
    assert done.returncode == 0, done.stdout + done.stderr


def test_mypy_strict_on_the_cores():
    done = run('mypy', '--strict', '--no-incremental', *MYPY_PATHS)
    assert done.returncode == 0, done.stdout + done.stderr
