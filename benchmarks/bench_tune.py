"""Time ``tricopter tune`` on ``sweeps/circle_robustness.toml`` per kind (the issue's ≤ 15 min).

Run: ``.venv/bin/python benchmarks/bench_tune.py [--kinds pid lqg ...] [--trials N] [--runs N]``. Each kind is
tuned from scratch in a temporary directory by the command itself (compiled code from the disk
cache; the first call of a cold cache also pays the compile); prints JSON per kind: the whole
command's wall time, the study's, the trials, seconds per trial, and the tuned and held-out
objectives. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "sweeps" / "circle_robustness.toml"
KINDS = ("pid", "lqg", "hinf", "cascaded_pid", "adaptive_st")


def _sweep_with_runs(tmp: Path, runs: int) -> Path:
    """The sweep file with ``runs`` runs per trial and held out (its scenario's path made absolute)."""
    import tomllib

    import tomli_w

    table = tomllib.loads(SWEEP.read_text())
    table["scenario"] = str((SWEEP.parent / table["scenario"]).resolve())
    table["tune"] = {**table.get("tune", {}), "runs_per_trial": runs, "held_out_runs": runs}
    path = tmp / SWEEP.name
    path.write_text(tomli_w.dumps(table))
    return path


def tune_once(kind: str, trials: int | None, runs: int | None = None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / kind
        sweep = _sweep_with_runs(Path(tmp), runs) if runs else SWEEP
        cmd = [sys.executable, "-m", "tricopter", "tune", str(sweep), "--controller", kind, "--out", str(out)]
        cmd.append("--quiet")
        if trials is not None:
            cmd += ["--trials", str(trials)]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        wall = time.perf_counter() - t0
        summary = json.loads((out / "tune.json").read_text())
    study_s = summary["wall_s_this_session"]
    return {
        "command_wall_s": round(wall, 1),
        "study_wall_s": round(study_s, 1),
        "trials": summary["trials"],
        "s_per_trial": round(study_s / summary["trials"], 2),
        "objective_tuned": summary["best"]["objective"],
        "objective_held_out": summary["held_out"]["best"]["objective"],
        "success_held_out": summary["held_out"]["best"]["success_rate"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    ap.add_argument("--trials", type=int, help="override the sweep's [tune] trials")
    ap.add_argument("--runs", type=int, help="override its runs per trial and held out")
    args = ap.parse_args()
    print(json.dumps({k: tune_once(k, args.trials, args.runs) for k in args.kinds}, indent=2))


if __name__ == "__main__":
    main()
