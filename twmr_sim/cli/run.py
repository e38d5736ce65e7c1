# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr run``: the paper's scenario (or any parameter file), offline or through ROS."""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any, Dict, List

from twmr_control.ros import EXECUTORS
from twmr_sim.cli.progress import progress
from twmr_sim.offline.outputs import default_run_dir, write_run
from twmr_sim.offline.runner import run_offline
from twmr_sim.offline.scenario import Scenario
from twmr_sim.plant.parameters import ENGINES


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options every simulating command shares.

    The options: --config, --scenario, --duration, --switching, --set.
    """
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS 2 parameter file (default: the installed config/paper.yaml)')
    parser.add_argument('--scenario', default=None, metavar='NAME|FILE',
                        help='parameter file layered over --config: a NAME of '
                             'config/scenarios/NAME.yaml (e.g. disturbance_constant) or a '
                             'path; --set goes on top')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help="simulated time [s] (default: the path's duration, 245.66 s)")
    parser.add_argument('--switching', choices=('sign', 'sat', 'tanh'), default=None,
                        help='ISMC switching function (default: from the config, sign)')
    parser.add_argument('--plant', choices=ENGINES, default=None,
                        help='simulated robot: model (Eq. 12, RK4) or mujoco (the MuJoCo '
                             'engine; the [mujoco] extra); default: from the config, model')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NODE.PARAM=VALUE',
                        help='override one parameter, e.g. controller_node.gains.C1=12.0')


def scenario_overrides(args: argparse.Namespace) -> List[str]:
    """The ``NODE.PARAM=VALUE`` overrides of ``args``: --set, then --switching and --plant."""
    overrides = list(args.overrides)
    if args.switching:
        overrides.append(f'controller_node.switching={args.switching}')
    if getattr(args, 'plant', None):
        overrides.append(f'plant_node.engine={args.plant}')
    return overrides


UNTIL_GOAL_EXTRA_S = 60.0  # --until-goal without --duration: the path's duration + this


def load_scenario(args: argparse.Namespace) -> Scenario:
    """The Scenario of ``args``: --config, then --scenario over it, then --set/--switching.

    With ``--until-goal`` and no ``--duration`` the cap is the path's duration plus
    ``UNTIL_GOAL_EXTRA_S``.

    Raises:
        ParameterError: A parameter is missing or out of range.
        ConfigFileError: A parameter file cannot be read.
    """
    scenario = Scenario.load(args.config, scenario_overrides(args), args.duration,
                             scenario=getattr(args, 'scenario', None))
    if getattr(args, 'until_goal', False) and args.duration is None:
        scenario = replace(scenario,
                           duration_s=scenario.trajectory.duration + UNTIL_GOAL_EXTRA_S)
    return scenario


def _number(value: Any, digits: int) -> str:
    """``value`` with ``digits`` decimals, or ``n/a`` for None (e.g. a run shorter than 10 s)."""
    return 'n/a' if value is None else f'{value:.{digits}f}'


def _settling(value: Any) -> str:
    """A settling time [s] to 10 ms (the paper's control period), or ``not settled`` for None."""
    return 'not settled' if value is None else f'{value:.2f} s'


def summary(metrics: Dict[str, Any]) -> str:
    """The one-line summary ``twmr run`` prints of a run's metrics, figures rounded."""
    settling = metrics['settling_time_s']
    text = (f"settling 1cm/1deg {_settling(settling['1cm_1deg'])}, 1mm/0.5deg "
            f"{_settling(settling['1mm_0.5deg'])}; error RMS "
            f"{_number(metrics['error_rms_mm'], 3)} mm; v mean "
            f"{_number(metrics['v_mean_mm_s'], 2)} mm/s (std {_number(metrics['v_std_mm_s'], 3)});"
            f" {_number(metrics['real_time_factor'], 0)}x real time")
    faults = metrics.get('faults')
    if faults:
        text += (f"; odometry: {faults['odometry_dropped']} samples dropped, latency "
                 f"{faults['odometry_latency_s']:g} s, {faults['command_timeout_periods']} "
                 'periods past the command timeout')
    drift = metrics.get('odometry_drift')
    if drift:
        text += (f"; odom - ground_truth at the end {drift['position_final_mm']:.1f} mm, "
                 f"{drift['heading_final_deg']:.2f} deg (max {drift['position_max_mm']:.1f} "
                 f"mm, {drift['heading_max_deg']:.2f} deg)")
    return text


def handle_run(args: argparse.Namespace) -> int:
    """``twmr run``: run offline or through ROS, write the run folder, print a summary."""
    scenario = load_scenario(args)  # every parameter is checked before anything is written
    out = args.out or default_run_dir('offline' if args.offline else 'ros')
    duration_s = scenario.steps * scenario.control_period_ns * 1e-9
    with progress(duration_s, 'sim s', 'twmr run') as bar:
        observer = bar.reach if bar.enabled else None
        if args.offline:
            result = run_offline(scenario, progress=observer, until_goal=args.until_goal)
            metrics = write_run(out, result, scenario)
        else:
            from twmr_sim.ros.graph import run_ros
            metrics = run_ros(scenario, out, record=not args.no_bag, executor=args.executor,
                              progress=observer, until_goal=args.until_goal)
    print(summary(metrics))
    if args.until_goal:
        goal = metrics.get('time_to_goal_s')
        print('goal not reached by the end of the run' if goal is None
              else f'goal reached at {goal:.2f} s')
    print(f'outputs in {out}/')
    return 0


def register(subparsers: Any) -> None:
    """Add ``twmr run`` to the command line."""
    parser = subparsers.add_parser(
        'run', help='run a scenario (default: the paper) and write metrics, time series, bag',
        description='Run plant, path and controller: through ROS on sim time in lockstep '
                    '(default, recorded to DIR/bag), or offline without ROS (--offline).')
    add_scenario_arguments(parser)
    parser.add_argument('--offline', action='store_true', help='pure Python, no ROS graph')
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output folder (default: runs/<time>-<mode>)')
    parser.add_argument('--until-goal', action='store_true',
                        help='end at the goal (trajectory over, robot at rest at its end '
                             'within controller_node.goal_*); --duration is the cap (default: '
                             f"the path's duration + {UNTIL_GOAL_EXTRA_S:g} s)")
    parser.add_argument('--no-bag', action='store_true', help='ROS mode: do not record a bag')
    parser.add_argument('--executor', choices=EXECUTORS, default=EXECUTORS[0],
                        help="ROS mode: rclpy's EventsExecutor (events, the default) or the "
                             'SingleThreadedExecutor (single)')
    parser.set_defaults(handler=handle_run)
