"""``tricopter bench``: the simulator's measured speed."""

from __future__ import annotations

import argparse
import json

__all__ = ["register"]


def register(sub) -> None:
    """Add ``bench`` to the command's sub-parsers."""
    p = sub.add_parser("bench", help="measure simulation speed (steps/s, compile and start times)")
    p.add_argument("--quick", action="store_true", help="short runs")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args: argparse.Namespace) -> int:
    from ..bench import format_bench, run_bench

    result = run_bench(quick=args.quick)
    print(json.dumps(result, indent=2) if args.json else format_bench(result))
    return 0
