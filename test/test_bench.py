# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr bench --quick`` as a smoke test: it finishes and writes a valid table.

Nothing about speed is asserted (these machines are shared and noisy); the figures go into
the closing notes and the README from full ``twmr bench`` runs.
"""
from __future__ import annotations

import json
import math

from twmr_sim.analysis.bench import BENCHES
from twmr_sim.cli.main import main


def test_quick_bench_writes_every_row_as_json(tmp_path, capfd) -> None:
    out = tmp_path / 'bench.json'
    assert main(['bench', '--quick', '--out', str(out)]) == 0
    result = json.loads(out.read_text())
    assert result['quick'] is True and result['machine']['cpus'] >= 1
    benches = {row['bench'] for row in result['rows']}
    assert benches == set(BENCHES)
    for row in result['rows']:
        assert 'error' not in row, row
        assert row['min'] <= row['median'] <= row['max'], row
        assert all(math.isfinite(row[key]) and row[key] > 0 for key in ('median', 'min', 'max'))
    table = capfd.readouterr().out
    assert all(row['name'] in table for row in result['rows'])
