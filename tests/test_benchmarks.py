"""Every benchmark runs: its smallest case, so that none of them can rot unseen (timings are not
asserted; speed is measured by the benchmarks themselves and ``tricopter bench``)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SMALLEST = {
    "bench_parts.py": ["--calls", "1000"],
    "bench_rl.py": ["--seconds", "0.02", "--out", "{tmp}"],
    "bench_tune.py": ["--kinds", "pid", "--trials", "2", "--runs", "2"],
}


def test_every_benchmark_has_a_smallest_case():
    assert sorted(p.name for p in (ROOT / "benchmarks").glob("bench_*.py")) == sorted(SMALLEST)


@pytest.mark.parametrize("name", sorted(SMALLEST))
def test_a_benchmarks_smallest_case_runs(name, tmp_path):
    if name == "bench_rl.py":
        pytest.importorskip("gymnasium", reason="bench_rl needs the rl extra (gymnasium)")
    args = [a.format(tmp=tmp_path) for a in SMALLEST[name]]
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / name), *args], cwd=ROOT, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout)
    numbers = [v for d in result.values() for v in (d.values() if isinstance(d, dict) else [d])]
    assert numbers and all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 for v in numbers)
