# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""The ``twmr`` command: one entry point, one sub-command module per job.

Each module listed in ``COMMAND_MODULES`` exposes ``register(subparsers)``, which adds its
sub-commands, each with ``set_defaults(handler=fn)``; ``fn(args) -> int`` is the exit code.
Errors of the project's own kinds (``TwmrError``) end the command with a one-line message
and exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Optional, Sequence

from twmr_control.core.errors import TwmrError

COMMAND_MODULES = (
    'twmr_sim.cli.run',
    'twmr_sim.cli.bag',
    'twmr_sim.cli.report',
    'twmr_sim.cli.compare',
    'twmr_sim.cli.sweep',
    'twmr_sim.cli.tune',
    'twmr_sim.cli.bench',
)


def build_parser() -> argparse.ArgumentParser:
    """The ``twmr`` parser, with the sub-commands of every module of this build."""
    parser = argparse.ArgumentParser(
        prog='twmr', description='KC + ISMC torque-level tracking for a two-wheeled robot.')
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and (name + '.').startswith(exc.name + '.'):
                continue  # that job is not part of this build
            raise
        module.register(subparsers)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """The ``twmr`` executable: run the sub-command of ``argv``; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except TwmrError as exc:
        print(f'twmr {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
