"""Env-steps/s of the RL environments against the number of vehicles, with and without the ESKF.

Run: ``.venv/bin/python benchmarks/bench_rl.py [--seconds 3] [--out out/bench_rl]``. Writes
``rl_env_steps.json`` and ``rl_env_steps.png`` (log-log, the issue's 200 k goal drawn); nothing is
asserted. The measurement is :func:`tricopter.bench._rl_env_steps_per_s` (``tricopter bench``'s).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from tricopter._threads import usable_cores
from tricopter.bench import _rl_env_steps_per_s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=3.0, help="timing per point (s)")
    p.add_argument("--out", type=Path, default=Path("out/bench_rl"))
    args = p.parse_args()
    result = _rl_env_steps_per_s(args.seconds)
    if not result:
        raise SystemExit("needs gymnasium: pip install -e '.[rl]'")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "rl_env_steps.json").write_text(json.dumps({"cores": usable_cores(), **result}, indent=2))
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    labels = {
        "eskf": "flight sensors + ESKF (hover.toml)",
        "direct": "flight sensors, no estimator (hover_direct.toml)",
    }
    for name, per in result.items():
        sizes = [int(n) for n in per if n != "single_env"]
        ax.loglog(sizes, [per[str(n)] for n in sizes], "o-", label=f"vector env, {labels[name]}")
        ax.axhline(per["single_env"], ls=":", color=ax.lines[-1].get_color(), lw=1)
    ax.axhline(200_000, color="k", lw=0.8, ls="--", label="goal: 200 k env-steps/s")
    ax.set(xlabel="vehicles N", ylabel="env-steps/s at 100 Hz",
           title=f"tricopter RL environments on {usable_cores()} cores (dotted: single env)")  # fmt: skip
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(args.out / "rl_env_steps.png", dpi=120)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
