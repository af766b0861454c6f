"""Every benchmark runs: its smallest case, so that none of them can rot unseen (timings are not
asserted; speed is measured by the benchmarks themselves and ``tricopter bench``)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SMALLEST = {
    "bench_parts.py": ["--calls", "1000", "--figure", "{tmp}/parts.png", "--before", "{tmp}/before.json"],
    "bench_rl.py": ["--seconds", "0.02", "--out", "{tmp}"],
    "bench_identify.py": ["--seconds", "24"],
    "bench_tune.py": ["--kinds", "pid", "--trials", "2", "--runs", "2"],
}


_PARTS_KEYS = (
    "sensors (18 normal draws)",
    "disturbances at the fan (gusts, 9 draws)",
    "reference",
    "plant step (RK4, normalise, ground)",
    "online metrics",
    "flight sensors per control step, direct readings",
    "flight sensors per control step, through the ESKF (100 Hz)",
    "controller update (adaptive_st)",
)


def test_every_benchmark_has_a_smallest_case():
    assert sorted(p.name for p in (ROOT / "benchmarks").glob("bench_*.py")) == sorted(SMALLEST)


@pytest.mark.parametrize("name", sorted(SMALLEST))
def test_a_benchmarks_smallest_case_runs(name, tmp_path):
    if name == "bench_rl.py":
        pytest.importorskip("gymnasium", reason="bench_rl needs the rl extra (gymnasium)")
    args = [a.format(tmp=tmp_path) for a in SMALLEST[name]]
    if name == "bench_parts.py":  # an earlier run's JSON to draw beside this one
        (tmp_path / "before.json").write_text(json.dumps(dict.fromkeys(_PARTS_KEYS, 100.0)))
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / name), *args], cwd=ROOT, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout)
    numbers = [v for d in result.values() for v in (d.values() if isinstance(d, dict) else [d])]
    assert numbers and all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 for v in numbers)
    for a in args:
        if a.endswith(".png"):
            assert Path(a).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="VmHWM is Linux's")
def test_a_child_reports_its_own_peak_memory_not_its_parents():
    """``getrusage``'s ``ru_maxrss`` survives ``exec``: a child started from a large parent would
    report the parent's size. ``peak_rss_mb`` reads the child's own high-water mark."""
    from tricopter.bench import peak_rss_mb

    ballast = np.ones(400 * 2**20 // 8)  # 400 MB, touched
    parent = peak_rss_mb()
    code = "from tricopter.bench import peak_rss_mb; print(peak_rss_mb())"
    child = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    assert parent > 400.0
    assert child < parent - 300.0
    assert ballast[-1] == 1.0
