# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""A recorded ``twmr run`` (real ROS graph, real bag) and what reads it.

Independent readers, the report, replay regression, and the report's errors on bags that
cannot give it what it needs.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
import shutil

import numpy as np
import pytest
import yaml

from twmr_sim.analysis.run_data import RunData
from twmr_sim.cli.main import main

DURATION_S = 12.0  # > 10 s, so the steady-state metrics exist
STEPS = 1201


@pytest.fixture(scope='module')
def recorded_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('run') / 'paper'
    assert main(['run', '--duration', str(DURATION_S), '--out', str(out)]) == 0
    return out


def _counts_rosbags(bag: Path) -> dict:
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        counts: dict = {}
        for connection, _, _ in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
        return counts


def _counts_mcap(bag: Path) -> dict:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    counts: dict = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as handle:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            for _, channel, _, decoded in reader.iter_decoded_messages():
                assert decoded is not None
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def test_run_folder_holds_outputs_and_a_rosbag2_bag(recorded_run: Path) -> None:
    assert {'metrics.json', 'timeseries.csv', 'parameters.yaml', 'bag'} <= {
        p.name for p in recorded_run.iterdir()}
    info = yaml.safe_load((recorded_run / 'bag' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    listed = {entry['topic_metadata']['name']: entry['message_count']
              for entry in info['topics_with_message_count']}
    assert sum(listed.values()) == info['message_count']
    for topic in ('/odom', '/ground_truth', '/joint_states', '/clock', '/wheel_torques',
                  '/controller_node/state', '/reference'):
        assert listed[topic] == STEPS, topic  # one message per control period, none lost
    assert listed['/path'] == 1
    assert listed['/controller_node/active'] == 1  # True at the first step, never False


def test_two_independent_readers_agree_with_the_metadata(recorded_run: Path) -> None:
    bag = recorded_run / 'bag'
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    listed = {entry['topic_metadata']['name']: entry['message_count']
              for entry in info['topics_with_message_count'] if entry['message_count']}
    assert _counts_rosbags(bag) == listed
    assert _counts_mcap(bag) == listed


def test_report_reproduces_the_run_metrics_and_draws_the_figures(recorded_run: Path,
                                                                 tmp_path: Path) -> None:
    out = tmp_path / 'report'
    assert main(['report', str(recorded_run), '--out', str(out)]) == 0
    run = json.loads((recorded_run / 'metrics.json').read_text())
    report = json.loads((out / 'metrics.json').read_text())
    assert report.keys() == run.keys()

    def compare(a, b, key):
        if isinstance(a, dict):
            for name in a:
                compare(a[name], b[name], f'{key}.{name}')
        elif isinstance(a, list):
            for i, (x, y) in enumerate(zip(a, b)):
                compare(x, y, f'{key}[{i}]')
        elif a is None or b is None:
            assert a is b, key
        else:
            assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), (key, a, b)

    compare(run, report, 'metrics')
    for name in ('fig4_trajectory_start.png', 'fig5_trajectory.png', 'fig6_errors_start.png',
                 'fig7_errors.png', 'fig8_velocity.png', 'wheel_torques.png',
                 'sliding_surfaces.png'):
        png = out / name
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
        assert f']({name})' in (out / 'report.md').read_text()


def test_report_time_series_equal_the_run_time_series(recorded_run: Path) -> None:
    data = RunData(recorded_run)
    recorded = np.loadtxt(recorded_run / 'timeseries.csv', delimiter=',', skiprows=1)
    assert data.timeseries.shape == recorded.shape
    np.testing.assert_allclose(data.timeseries, recorded, rtol=0, atol=1e-9)


def test_replay_check_reproduces_the_recorded_torques_exactly(recorded_run: Path,
                                                              capsys) -> None:
    assert main(['replay-check', str(recorded_run)]) == 0
    assert f'all {STEPS} torques reproduced exactly' in capsys.readouterr().out


def test_replay_check_detects_a_changed_controller(recorded_run: Path, capsys) -> None:
    assert main(['replay-check', str(recorded_run),
                 '--set', 'controller_node.gains.C1=10.5']) == 1
    assert 'torques differ' in capsys.readouterr().out


def _bag_copy_without(recorded_run: Path, tmp_path: Path, topics: set) -> Path:
    """A real rosbag2 bag holding the run's messages except ``topics`` (rosbags Writer)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    target = tmp_path / 'partial'
    with AnyReader([recorded_run / 'bag']) as reader, \
            Writer(target, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for connection, timestamp, data in reader.messages():
            if connection.topic in topics:
                continue
            if connection.topic not in connections:
                connections[connection.topic] = writer.add_connection(
                    connection.topic, connection.msgtype, typestore=reader.typestore)
            writer.write(connections[connection.topic], timestamp, data)
    return target


@pytest.mark.parametrize('missing', ['/reference', '/wheel_torques'])
def test_report_names_the_missing_topic(recorded_run: Path, tmp_path: Path, capsys,
                                        missing: str) -> None:
    bag = _bag_copy_without(recorded_run, tmp_path, {missing})
    assert main(['report', str(bag), '--out', str(tmp_path / 'r')]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'Traceback' not in err
    assert str(bag) in err and missing.lstrip('/') in err
    assert not (tmp_path / 'r').exists()


def test_report_uses_odom_and_receive_times_without_truth_and_state(
        recorded_run: Path, tmp_path: Path) -> None:
    """A real robot's bag: odom, reference and wheel_torques only."""
    bag = _bag_copy_without(recorded_run, tmp_path,
                            {'/ground_truth', '/controller_node/state'})
    data = RunData(bag)
    assert data.truth_topic == '/odom'
    recorded = np.loadtxt(recorded_run / 'timeseries.csv', delimiter=',', skiprows=1)
    assert len(data.timeseries) >= len(recorded) - 2
    torques = data.timeseries[:, -2:]
    by_time = {round(row[0] * 100): row[-2:] for row in recorded}
    matched = sum(np.array_equal(by_time[round(row[0] * 100)], torque)
                  for row, torque in zip(data.timeseries, torques))
    assert matched >= 0.99 * len(torques)  # torques paired with their odometry stamps


def test_report_refuses_empty_truncated_and_missing_bags(recorded_run: Path, tmp_path: Path,
                                                         capsys) -> None:
    cases = {}
    empty = tmp_path / 'empty'
    empty.mkdir()
    cases['empty folder'] = empty
    truncated = tmp_path / 'truncated'
    shutil.copytree(recorded_run / 'bag', truncated)
    mcap = next(truncated.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:200])
    cases['truncated mcap'] = truncated
    cases['no such path'] = tmp_path / 'nothing-here'
    for name, bag in cases.items():
        assert main(['report', str(bag), '--out', str(tmp_path / 'out')]) == 2, name
        err = capsys.readouterr().err.strip()
        assert err.count('\n') == 0 and 'Traceback' not in err, (name, err)
        assert str(bag) in err, (name, err)
    assert not (tmp_path / 'out').exists()


def test_report_opens_the_bag_of_a_run_killed_with_sigkill(tmp_path: Path) -> None:
    """The bag of a ``twmr run`` killed mid-run still gives a report.

    The bag has no metadata.yaml and an MCAP without summary; the report has everything
    flushed before the kill.
    """
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / 'killed'
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    process = subprocess.Popen([sys.executable, '-m', 'twmr_sim.cli.main', 'run', '--duration',
                                '200', '--out', str(out)], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120.0
        bag = None
        while time.monotonic() < deadline:  # wait until a few MB of the run are on disk
            files = sorted(tmp_path.glob('.killed.partial-*/bag/*.mcap'))
            if files and files[0].stat().st_size > 2_000_000:
                bag = files[0].parent
                break
            assert process.poll() is None, 'twmr run ended before it was killed'
            time.sleep(0.2)
        assert bag is not None, 'the recording did not grow to 2 MB within 120 s'
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    assert not (bag / 'metadata.yaml').exists()
    report = tmp_path / 'report'
    assert main(['report', str(bag), '--out', str(report)]) == 0
    metrics = json.loads((report / 'metrics.json').read_text())
    data = RunData(bag)
    assert len(data.timeseries) > 100
    assert metrics['settling_time_s']['1cm_1deg'] is not None


@pytest.mark.parametrize('storage', ['sqlite3', 'ros1'])
def test_a_bag_converted_by_rosbags_gives_the_same_report(recorded_run: Path, tmp_path: Path,
                                                          capsys, storage: str) -> None:
    """rosbags-convert's sqlite3 and ROS 1 copies of the run: the same metrics and rows."""
    from rosbags.convert import convert

    from twmr_sim.bag.reader import BagReader

    target = tmp_path / ('converted' if storage == 'sqlite3' else 'run.bag')
    convert([recorded_run / 'bag'], target, 'sqlite3' if storage == 'sqlite3' else 'mcap', 9,
            None, 'file', None, None, [], [], [], [])
    assert BagReader(target).storage == storage
    reports = {}
    for name, bag in (('mcap', recorded_run / 'bag'), (storage, target)):
        out = tmp_path / f'report_{name}'
        assert main(['report', str(bag), '--out', str(out)]) == 0
        reports[name] = [(out / f).read_text() for f in ('metrics.json', 'timeseries.csv')]
    assert reports[storage] == reports['mcap']
    assert 'warning' not in capsys.readouterr().err
    assert main(['replay-check', str(target), '--config',
                 str(recorded_run / 'parameters.yaml')]) == 0
    assert f'all {STEPS} torques reproduced exactly' in capsys.readouterr().out


def test_a_damaged_chunk_gives_the_report_of_the_rest_with_one_warning(
        recorded_run: Path, tmp_path: Path, capsys) -> None:
    bag = tmp_path / 'damaged'
    shutil.copytree(recorded_run / 'bag', bag)
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    data[len(data) // 2:len(data) // 2 + 4096] = bytes(4096)  # a disk block inside a chunk
    mcap.write_bytes(bytes(data))
    out = tmp_path / 'report'
    assert main(['report', str(bag), '--out', str(out)]) == 0
    captured = capsys.readouterr()
    [warning] = captured.err.strip().splitlines()
    assert warning.startswith('twmr report: warning: skipped 1 damaged record(s), losing ')
    assert '/odom ' in warning and 'chunk checksum mismatch' in warning
    steps = int(captured.out.split('(')[1].split()[0])
    assert 0.5 * STEPS < steps < STEPS
    assert '**The bag is damaged:** skipped 1 damaged record(s)' in (out / 'report.md').read_text()
    assert main(['replay-check', str(bag)]) == 0
    captured = capsys.readouterr()
    assert 'torques reproduced exactly' in captured.out
    assert captured.err.startswith('twmr replay-check: warning: skipped 1 damaged record(s)')
