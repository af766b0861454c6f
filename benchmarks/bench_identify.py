"""Time ``tricopter identify`` on a log of the given length (the issue's 60 s log in <= 60 s).

Run: ``.venv/bin/python benchmarks/bench_identify.py [--seconds 60] [--repeats 1]``. Flies
``scenarios/sysid_doublets.toml`` for that long (its steps beyond the end left out), then times
reading the run directory and the fit from ``scenarios/vehicles/jin2017_guess.toml``
(:func:`tricopter.bench._identify_log`); prints JSON per repeat: the log's length, the wall time,
the flights of the log the fit took and its worst error on b, J and the motor time constant (%).
Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json

from tricopter.bench import _identify_log


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="the log's length (s, >= 24: every axis excited)")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    print(json.dumps({f"repeat_{i}": _identify_log(args.seconds) for i in range(args.repeats)}, indent=2))


if __name__ == "__main__":
    main()
