"""How far ``tricopter identify``'s intervals hold on ArduPilot logs: fly many mis-labelled vehicles
with the real ArduCopter, identify each log, and measure the model error beyond the statistical
intervals (how ``tricopter.identify.dataflash.MODEL_ERROR_REL`` was found; docs/identify.md, "How
far the intervals can be trusted").

Run (an ArduCopter SITL binary needed; each flight ~1 min, each fit ~1 min)::

    unshare -rn bash -c "ip link set lo up && .venv/bin/python examples/sitl_identify_coverage.py \\
        --arducopter ../shared/tools/ardupilot-sitl/arducopter --flights 16 --seed 1 --out out/coverage"

For flight ``i``, a generic_y3 drawn from ``numpy.random.default_rng(seed)`` (mass x1.0-1.3, each
inertia x1.0-1.5 within the triangle inequality, b x0.85-1.05, c x0.9-1.1, motor lag x1-2, servo
lag x0.8-1.5, drag x0.7-1.5) is served by the bridge while ArduCopter, given the nominal preset's
parameters, flies ``tricopter sitl fly-sysid`` (chirps of 8 and 12 s alternately, speedup 5); the
log is read from ``--imu`` with no model error and identified with the mass weighed. Written:
``OUT/flights.jsonl`` (per flight and unknown: estimate, statistical sigma, truth) and
``OUT/model_error.json``: per unknown,

1. ``k_ml = argmax_k L(k)``, ``L(k) = -1/2 sum_j [ln(s_j^2 + k^2) + e_j^2 / (s_j^2 + k^2)]`` with
   ``e_j`` the relative error and ``s_j`` the relative statistical sigma of flight ``j``;
2. ``k_95``: the largest ``k`` with ``2 (L(k_ml) - L(k)) <= 2.71`` (one-sided 95 %);
3. ``k``: ``k_95`` rounded up to 1, 2 or 5 in its decade, and the coverage of ``|e| <= 2 sqrt(s^2 + k^2)``.

Flights already in ``flights.jsonl`` are not flown again.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "scenarios" / "sitl_tri.toml"
SERVED = ROOT / "scenarios" / "sitl_tri_mislabelled.toml"


def served_table(rng: np.random.Generator) -> str:
    """The ``[vehicle]`` tables of one randomly mis-labelled generic_y3 (TOML text)."""
    while True:
        jx, jy = 0.0125 * rng.uniform(1.0, 1.5), 0.0125 * rng.uniform(1.0, 1.5)
        jz = 0.023 * rng.uniform(1.0, 1.5)
        if jz <= 0.98 * (jx + jy):  # a rigid body's inertias
            break
    quadratic = [0.03 * rng.uniform(0.7, 1.5)] * 2 + [0.05 * rng.uniform(0.7, 1.5)]
    return f"""[vehicle]
preset = "generic_y3"
[vehicle.overrides]
mass_kg = {rng.uniform(1.0, 1.3)!r}
inertia_kgm2 = [[{jx!r}, 0.0, 0.0], [0.0, {jy!r}, 0.0], [0.0, 0.0, {jz!r}]]
[vehicle.overrides.rotor]
thrust_coeff_Ns2prad2 = {5.5e-6 * rng.uniform(0.85, 1.05)!r}
reaction_coeff_m = {0.016 * rng.uniform(0.9, 1.1)!r}
time_constant_s = {0.03 * rng.uniform(1.0, 2.0)!r}
[vehicle.overrides.servo]
time_constant_s = {0.03 * rng.uniform(0.8, 1.5)!r}
[vehicle.overrides.drag]
quadratic_Ns2pm2 = {quadratic!r}

"""


def fly_and_identify(i: int, table: str, out: Path, arducopter: str, imu: str) -> dict | None:
    """One flight and its identification; None if the flight did not finish."""
    from tricopter.identify.dataflash import read_dataflash
    from tricopter.identify.fit import identify
    from tricopter.params import load_vehicle

    d = out / f"flight_{i:02d}"
    d.mkdir(parents=True, exist_ok=True)
    base = SERVED.read_text()
    (d / "served.toml").write_text(base.split("[vehicle]")[0] + table + "[initial]" + base.split("[initial]")[1])
    command = [sys.executable, "-m", "tricopter", "sitl", "fly-sysid", str(d / "served.toml"), "--params-from",
               str(NOMINAL), "--out", str(d), "--chirp-s", "8" if i % 2 == 0 else "12", "--speedup", "5",
               "--arducopter", arducopter]  # fmt: skip
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        print(f"flight {i}: fly-sysid exit {done.returncode}: {done.stderr[-300:]}", file=sys.stderr)
        return None
    served = json.loads((d / "report.json").read_text())["served"]
    start = load_vehicle("generic_y3").replace(mass_kg=served["mass_kg"])
    log = dataclasses.replace(read_dataflash(d / "sysid.BIN", start, imu), model_error_rel={})
    ident = identify(log, start)
    rows = {
        e.name: {"value": e.value, "sigma": e.sigma, "truth": served[e.name], "determined": e.determined}
        for e in ident.estimates
    }
    return {"flight": i, "imu": imu, "rows": rows}


def _round_up(k: float) -> float:
    if k <= 0.0:
        return 0.0
    decade = 10.0 ** math.floor(math.log10(k))
    return next(m * decade for m in (1.0, 2.0, 5.0, 10.0) if k <= m * decade * (1.0 + 1e-9))


def model_error(flights: list[dict]) -> dict[str, dict[str, float]]:
    """Per unknown: the maximum-likelihood and bound model errors and the coverage (module docstring)."""
    grid = np.concatenate([[0.0], np.geomspace(1e-6, 3.0, 8000)])
    result = {}
    for name in flights[0]["rows"]:
        rows = [f["rows"][name] for f in flights if f["rows"][name]["determined"]]
        if len(rows) < 2:
            continue
        e = np.array([r["value"] / r["truth"] - 1.0 for r in rows])
        s = np.array([r["sigma"] / r["value"] for r in rows])
        loglik = np.array([-0.5 * np.sum(np.log(s**2 + k**2) + e**2 / (s**2 + k**2)) for k in grid])
        best = int(np.argmax(loglik))
        k95 = float(grid[np.flatnonzero(2.0 * (loglik[best] - loglik) <= 2.71).max()])
        k = _round_up(k95)
        result[name] = {
            "flights": len(rows),
            "error_rms": float(np.sqrt(np.mean(e**2))),
            "k_ml": float(grid[best]),
            "k_95": k95,
            "k": k,
            "inside_2sigma_statistical": float(np.mean(np.abs(e) <= 2.0 * s)),
            "inside_2sigma_with_k": float(np.mean(np.abs(e) <= 2.0 * np.hypot(s, k))),
        }
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arducopter", required=True, help="the ArduCopter SITL program")
    parser.add_argument("--flights", type=int, default=16)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--imu", choices=("SIDD", "IMU"), default="SIDD")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if not 2 <= args.flights <= 1000:
        parser.error(f"--flights must be in [2, 1000], got {args.flights}")
    args.out.mkdir(parents=True, exist_ok=True)
    record = args.out / "flights.jsonl"
    done = [json.loads(line) for line in record.read_text().splitlines()] if record.is_file() else []
    rng = np.random.default_rng(args.seed)
    for i in range(args.flights):
        table = served_table(rng)  # drawn for every flight, flown or not: the same seed, the same vehicles
        if any(f["flight"] == i and f["imu"] == args.imu for f in done):
            continue
        flight = fly_and_identify(i, table, args.out, args.arducopter, args.imu)
        if flight is not None:
            done.append(flight)
            with record.open("a") as f:
                f.write(json.dumps(flight) + "\n")
        print(f"flight {i + 1}/{args.flights} {'identified' if flight else 'failed'}", file=sys.stderr)
    flights = [f for f in done if f["imu"] == args.imu]
    result = model_error(flights)
    (args.out / "model_error.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
