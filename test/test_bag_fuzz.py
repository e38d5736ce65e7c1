# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Damaged bags, generated: every reader of bags ends in a result or one ``BagError``.

A seeded generator damages copies of real bags: a run recorded here (MCAP) and its sqlite3 and
ROS 1 conversions (rosbags' converter), and rosbag2's own fixture bags. Damage: flipped bits,
truncation at every kind of record boundary (and inside records), blocks overwritten inside
chunks (or SQLite pages), record lengths overwritten, a zeroed tail, mangled ``metadata.yaml``
fields. Each case runs the reader API (open, every message deserialised), ``twmr report`` and
``twmr replay-check`` in-process and the player's reading path without publishing, each under
a time limit; each must end in a result, or a ``BagError`` (exit code 2 and one line), never
another exception and never a hang. The report's figures are not drawn (they read no bag).

``TWMR_FUZZ_CASES`` (default 100) sets the number of cases, ``TWMR_FUZZ_SEED`` the seed,
``TWMR_FUZZ_CASE`` runs only that case; with ``-s`` the figures are printed.
"""
from __future__ import annotations

from collections import Counter
import os
from pathlib import Path
import random
import shutil
import signal
import struct
import time
import traceback
from typing import Any, Callable, Dict, List, Optional, Tuple

import pytest
import yaml

from twmr_sim.analysis import report as report_module
from twmr_sim.bag.player import playback_start, PlayOptions, schedule
from twmr_sim.bag.reader import BagReader
from twmr_sim.cli.main import main
from twmr_sim.errors import BagError

CASES = int(os.environ.get('TWMR_FUZZ_CASES', '100'))
SEED = int(os.environ.get('TWMR_FUZZ_SEED', '14'))
ONLY = os.environ.get('TWMR_FUZZ_CASE')
CASE_LIMIT_S = 20.0  # per reader call: a hang, not a slow machine, exceeds it
MCAP_MAGIC = b'\x89MCAP0\r\n'
MCAP_RECORD = struct.Struct('<BQ')
FIXTURE_BAGS = ('talker', 'test_bag_for_seek', 'cdr_test', 'sqlite3/talker',
                'sqlite3/cdr_test')


class Hang(Exception):
    """A reader call ran past ``CASE_LIMIT_S``."""


def _alarm(signum: int, frame: Any) -> None:
    raise Hang(f'no result within {CASE_LIMIT_S} s')


@pytest.fixture(scope='module')
def sources(tmp_path_factory) -> Dict[str, Path]:
    """The bags to damage: name -> bag directory (a run's bag has parameters.yaml beside it)."""
    from rosbags.convert import convert

    root = tmp_path_factory.mktemp('fuzz_sources')
    run = root / 'run'
    assert main(['run', '--duration', '2', '--out', str(run)]) == 0
    found = {'run/mcap': run / 'bag'}
    for name, bag, target, storage in (
            ('run/sqlite3', root / 'sqlite3' / 'bag', root / 'sqlite3' / 'bag', 'sqlite3'),
            ('run/ros1', root / 'ros1' / 'bag', root / 'ros1' / 'bag' / 'run.bag', 'mcap')):
        target.parent.mkdir(parents=True, exist_ok=True)
        convert([run / 'bag'], target, storage, 9, None, 'file', None, None, [], [], [], [])
        found[name] = bag
        shutil.copy(run / 'parameters.yaml', bag.parent)
    fixtures = Path(__file__).resolve().parents[1].parent / 'shared' / 'fixtures' / 'rosbag2'
    for name in FIXTURE_BAGS:
        if (fixtures / name).is_dir():
            found[name] = fixtures / name
    return found


# --- damage -------------------------------------------------------------------------------


def mcap_boundaries(data: bytes) -> List[Tuple[str, int, int]]:
    """``(kind, start, end)`` of every record, top-level and inside uncompressed chunks."""
    found = []
    position = len(MCAP_MAGIC)
    while position + MCAP_RECORD.size <= len(data):
        opcode, length = MCAP_RECORD.unpack_from(data, position)
        end = position + MCAP_RECORD.size + length
        if end > len(data):
            break
        found.append((f'0x{opcode:02x}', position, end))
        if opcode == 0x06:  # chunk: its records, where uncompressed
            body = position + MCAP_RECORD.size
            (name_length,) = struct.unpack_from('<I', data, body + 28)
            inner = body + 32 + name_length + 8
            if name_length == 0:
                while inner + MCAP_RECORD.size <= end:
                    opcode, length = MCAP_RECORD.unpack_from(data, inner)
                    stop = inner + MCAP_RECORD.size + length
                    if stop > end:
                        break
                    found.append((f'chunk 0x{opcode:02x}', inner, stop))
                    inner = stop
        position = end
    return found


def ros1_boundaries(data: bytes) -> List[Tuple[str, int, int]]:
    """``(kind, start, end)`` of the top-level records of a ROS 1 bag (kind: its op)."""
    found = []
    position = data.index(b'\n') + 1
    while position + 4 <= len(data):
        (header_length,) = struct.unpack_from('<I', data, position)
        header_end = position + 4 + header_length
        if header_end + 4 > len(data):
            break
        header = data[position + 4:header_end]
        op = header[header.index(b'op=') + 3] if b'op=' in header else -1
        (data_length,) = struct.unpack_from('<I', data, header_end)
        end = header_end + 4 + data_length
        if end > len(data):
            break
        found.append((f'op {op}', position, end))
        position = end
    return found


def boundaries(path: Path, data: bytes) -> List[Tuple[str, int, int]]:
    if path.suffix == '.mcap':
        return mcap_boundaries(data)
    if path.suffix == '.bag':
        return ros1_boundaries(data)
    page = struct.unpack_from('>H', data, 16)[0] if len(data) > 18 else 4096
    page = 65536 if page == 1 else page or 4096
    return [('page', start, min(start + page, len(data)))
            for start in range(0, len(data), page)]


def flip_bits(rng: random.Random, path: Path, data: bytearray) -> str:
    offsets = [rng.randrange(len(data)) for _ in range(rng.choice((1, 1, 2, 4, 16)))]
    for offset in offsets:
        data[offset] ^= 1 << rng.randrange(8)
    return f'flipped bits at {sorted(offsets)[:4]}'


def truncate_at_boundary(rng: random.Random, path: Path, data: bytearray) -> str:
    records = boundaries(path, bytes(data))
    kind = rng.choice(sorted({k for k, _, _ in records}))
    _, start, end = rng.choice([r for r in records if r[0] == kind])
    cut = rng.choice((start, start + 1, start + 9, (start + end) // 2, end - 1, end))
    cut = max(0, min(cut, len(data)))
    del data[cut:]
    return f'cut at {cut} (record {kind} at {start}..{end})'


def truncate_anywhere(rng: random.Random, path: Path, data: bytearray) -> str:
    cut = rng.randrange(len(data))
    del data[cut:]
    return f'cut at {cut}'


def overwrite_block(rng: random.Random, path: Path, data: bytearray) -> str:
    records = boundaries(path, bytes(data))
    chunks = [r for r in records if r[0] in ('0x06', 'op 5', 'page')] or records
    _, start, end = rng.choice(chunks) if chunks else ('', 0, len(data))
    size = rng.choice((16, 64, 256, 1024, 4096))
    at = rng.randrange(start, max(start + 1, end))
    fill = rng.choice(('random', 'zeros', 'ones'))
    block = (bytes(rng.randrange(256) for _ in range(size)) if fill == 'random'
             else (b'\x00' if fill == 'zeros' else b'\xff') * size)
    data[at:at + size] = block[:max(0, len(data) - at)]
    return f'{fill} block of {size} at {at} (in {start}..{end})'


def overwrite_length(rng: random.Random, path: Path, data: bytearray) -> str:
    records = boundaries(path, bytes(data))
    if not records:
        return flip_bits(rng, path, data)
    kind, start, end = rng.choice(records)
    value = rng.choice((0, 1, 2**31, 2**32 - 1, 2**63, 2**64 - 1, end - start + 1,
                        len(data), rng.randrange(2**64)))
    if path.suffix == '.bag':
        struct.pack_into('<I', data, start, value & 0xFFFFFFFF)
    elif path.suffix == '.mcap':
        struct.pack_into('<Q', data, start + 1, value)
    else:
        return flip_bits(rng, path, data)
    return f'length of record {kind} at {start} set to {value}'


def zero_tail(rng: random.Random, path: Path, data: bytearray) -> str:
    at = rng.randrange(len(data))
    data[at:] = bytes(len(data) - at)
    return f'zeros from {at}'


FILE_DAMAGE = (flip_bits, truncate_at_boundary, truncate_anywhere, overwrite_block,
               overwrite_length, zero_tail)
WRONG_VALUES = ('garbage', '', -1, 0, 2**70, 1.5, float('inf'), [], {}, None, True, 'nine',
                '1e999', [1, 2], {'a': 1}, '- history: [', '\x00')


def _paths(node: Any, prefix: Tuple[Any, ...] = ()) -> List[Tuple[Any, ...]]:
    found = [prefix] if prefix else []
    if isinstance(node, dict):
        for key, value in node.items():
            found += _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            found += _paths(value, prefix + (index,))
    return found


def mangle_metadata(rng: random.Random, path: Path) -> str:
    text = path.read_text()
    how = rng.choice(('field', 'field', 'field', 'delete', 'text'))
    if how == 'text':
        lines = text.splitlines()
        at = rng.randrange(len(lines))
        change = rng.choice(('drop line', 'cut', 'insert'))
        if change == 'drop line':
            del lines[at]
        elif change == 'cut':
            lines = lines[:at] + [lines[at][:rng.randrange(len(lines[at]) + 1)]]
        else:
            line = lines[at]
            col = rng.randrange(len(line) + 1)
            lines[at] = line[:col] + rng.choice(':[]{}-#&*!|>\'"%@`,?') + line[col:]
        path.write_text('\n'.join(lines) + '\n')
        return f'metadata.yaml: {change} at line {at + 1}'
    document = yaml.safe_load(text)
    target = rng.choice(_paths(document))
    parent = document
    for key in target[:-1]:
        parent = parent[key]
    if how == 'delete':
        del parent[target[-1]]
        shown = 'deleted'
    else:
        value = rng.choice(WRONG_VALUES)
        parent[target[-1]] = value
        shown = f'= {value!r}'
    path.write_text(yaml.safe_dump(document))
    return f'metadata.yaml: {"/".join(map(str, target))} {shown}'


def damage(rng: random.Random, bag: Path) -> str:
    """Damage the copy ``bag`` (a directory) in place; say how."""
    metadata = bag / 'metadata.yaml'
    files = sorted(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3', '.bag'))
    if metadata.is_file() and rng.random() < 0.2:
        return mangle_metadata(rng, metadata)
    target = rng.choice(files)
    data = bytearray(target.read_bytes())
    how = rng.choice(FILE_DAMAGE)(rng, target, data)
    target.write_bytes(bytes(data))
    return f'{target.name}: {how}'


# --- the readers --------------------------------------------------------------------------


def read_all(bag: Path) -> str:
    reader = BagReader(bag)
    for _ in reader.deserialized():
        pass
    return f'{reader.message_count} messages, {len(reader.skipped_records)} skipped'


def play_without_publishing(bag: Path, rng: random.Random) -> str:
    reader = BagReader(bag)
    names = [t.name for t in reader.topics.values() if t.message_count]
    options = PlayOptions(rate=rng.choice((1.0, 10.0)),
                          start_offset=rng.choice((0.0, 0.0, 0.5)))
    start = playback_start(reader, names, options)
    if start is None:
        return 'nothing to play'
    timeline, start_ns = start
    items = sum(1 for _ in schedule(reader.messages(names, start_ns), timeline))
    return f'{items} scheduled'


def command(capsys, argv: List[str], out: Optional[Path] = None) -> str:
    """Run ``twmr`` in-process: exit 0/1, or 2 with one error line (and no output folder)."""
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    name = argv[0]
    assert code in (0, 1, 2), f'exit code {code}'
    assert 'Traceback' not in captured.err, captured.err
    assert all(line.startswith(f'twmr {name}: ') for line in lines), captured.err
    errors = [line for line in lines if line.startswith(f'twmr {name}: error: ')]
    warnings = [line for line in lines if line.startswith(f'twmr {name}: warning: ')]
    assert len(warnings) <= 1, captured.err
    if code == 2:
        assert len(errors) == 1, captured.err
        if out is not None:
            assert not out.exists(), 'a report folder written by a failed report'
        return 'error'
    assert not errors, captured.err
    return 'warned' if warnings else ('ok' if code == 0 else 'differ')


def within_limit(call: Callable[[], str]) -> Tuple[str, Optional[BaseException]]:
    """``(outcome, None)``, ``('BagError', None)``, or ``('defect', the exception)``."""
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, CASE_LIMIT_S)
    try:
        return call(), None
    except BagError:
        return 'BagError', None
    except Exception as exc:  # what the fuzz looks for: anything but a BagError
        return 'defect', exc
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def run_case(index: int, sources: Dict[str, Path], workdir: Path, capsys) -> Dict[str, Any]:
    rng = random.Random(f'{SEED}:{index}')
    name = rng.choice(sorted(sources) + ['run/mcap'] * 3)  # the project's own bag most
    case = workdir / f'case{index}'
    shutil.copytree(sources[name], case / 'bag')
    if (sources[name].parent / 'parameters.yaml').is_file():
        shutil.copy(sources[name].parent / 'parameters.yaml', case)
    how = damage(rng, case / 'bag')
    bag = case / 'bag'
    out = case / 'report'
    outcomes = {'case': index, 'bag': name, 'damage': how}
    started = time.monotonic()
    for step, call in (('read', lambda: read_all(bag)),
                       ('report', lambda: command(capsys, ['report', str(bag), '--out',
                                                           str(out)], out)),
                       ('replay', lambda: command(capsys, ['replay-check', str(bag)])),
                       ('play', lambda: play_without_publishing(bag, rng))):
        outcome, exc = within_limit(call)
        outcomes[step] = outcome
        if exc is not None:
            frame = traceback.extract_tb(exc.__traceback__)[-1]
            outcomes['defect'] = (f'{step}: {type(exc).__name__}: {exc} '
                                  f'({Path(frame.filename).name}:{frame.lineno})')
            break
    outcomes['seconds'] = time.monotonic() - started
    shutil.rmtree(case)
    return outcomes


def test_damaged_bags_end_in_a_result_or_one_bag_error(sources, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(report_module, 'draw_figures', lambda data, folder: [])
    indexes = [int(ONLY)] if ONLY is not None else range(CASES)
    results = [run_case(i, sources, tmp_path, capsys) for i in indexes]
    defects = [r for r in results if 'defect' in r]
    tally = Counter(r.get('report') for r in results)
    reads = Counter(r.get('read') == 'BagError' for r in results)
    by_bag = Counter((r['bag'], r.get('report')) for r in results)
    with capsys.disabled():
        print(f'\nfuzz (seed {SEED}): {len(results)} cases; report: {tally["ok"]} reports, '
              f'{tally["warned"]} reports with a warning, {tally["error"]} clean errors; '
              f'reader: {reads[False]} opened, {reads[True]} BagError; '
              f'{len(defects)} defects; slowest case '
              f'{max(r["seconds"] for r in results):.1f} s')
        print('  reports / reports with a warning / clean errors by bag: ' + ', '.join(
            f'{name} {by_bag[name, "ok"]}/{by_bag[name, "warned"]}/{by_bag[name, "error"]}'
            for name in sorted({r['bag'] for r in results})))
    assert not defects, '\n'.join(
        f'case {r["case"]} ({r["bag"]}, {r["damage"]}): {r["defect"]}' for r in defects[:20])
