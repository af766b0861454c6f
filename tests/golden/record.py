"""Record the golden data of ``tests/test_golden.py`` (run on purpose only, with a note why).

The data were recorded from the code before issue 10 replaced the readable and compiled twins by
one implementation: the compiled and readable loops then agreed to ~1e-13 on every case, so these
trajectories are what both computed. Each case stores its scenario table (so later changes to the
test helpers cannot change the case), its seed and every array of the run, decimated.

    python tests/golden/record.py        # rewrites tests/golden/*.npz, *.json, *.parquet
"""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from helpers import ARRAYS, BASE, KINDS, free_flight_table, short_table  # noqa: E402
from tricopter.experiments import jin2017  # noqa: E402
from tricopter.outputs import jsonable  # noqa: E402
from tricopter.sim.run import run_scenario  # noqa: E402
from tricopter.sim.scenario import scenario_from_table  # noqa: E402


def cases() -> dict[str, tuple[dict, int | None, int]]:
    """name -> (scenario table, seed or None for the table's, decimation)."""
    out = {}
    for kind in KINDS:
        out[f"short_{kind}"] = (short_table(kind), None, 10)
        out[f"free_{kind}"] = (free_flight_table(kind), 11, 10)
    t = short_table("hinf", 4.0)
    t["disturbances"][1]["torque_B_Nm"] = [8.0, 0.0, 0.0]
    out["termination_hinf"] = (t, None, 10)
    for kind in jin2017.CONTROLLERS:
        out[f"experiment_{kind}"] = (jin2017.experiment_table(kind), 2017, 500)
    return out


def decimate(n: int, every: int) -> np.ndarray:
    rows = np.arange(0, n, every)
    return rows if rows[-1] == n - 1 else np.append(rows, n - 1)


def main() -> None:
    arrays: dict[str, np.ndarray] = {}
    meta: dict[str, dict] = {}
    for name, (table, seed, every) in cases().items():
        s = scenario_from_table(copy.deepcopy(table), base_dir=BASE)
        r = run_scenario(s, seed=seed)
        rows = decimate(r.t_s.size, every)
        for a in ARRAYS:
            arrays[f"{name}/{a}"] = getattr(r, a)[rows]
        arrays[f"{name}/rows"] = rows
        meta[name] = {
            "table": table,
            "seed": seed,
            "every": every,
            "n_rows": int(r.t_s.size),
            "termination": r.termination,
            "t_end_s": r.t_end_s,
            "signal_names": list(r.signal_names),
        }
        if name.startswith("experiment_"):
            meta[name]["experiment_metrics"] = jsonable(jin2017.experiment_metrics(r))
        print(name, r.termination, r.t_s.size, file=sys.stderr)
    np.savez_compressed(HERE / "runs.npz", **arrays)
    (HERE / "runs.json").write_text(json.dumps(jsonable(meta), indent=1) + "\n")


if __name__ == "__main__":
    main()
