"""``tricopter trim``, ``linearize``, ``design`` and ``check-gains``: a vehicle's models and the
controllers' designs, printed."""

from __future__ import annotations

import argparse
import json

from ..errors import TricopterError
from ..units import deg, kradps, rpm
from .common import bounded, load_vehicle_arg, nonnegative_float

__all__ = ["register"]


def register(sub) -> None:
    """Add ``trim``, ``linearize``, ``design`` and ``check-gains`` to the command's sub-parsers."""
    p = sub.add_parser("trim", help="hover equilibrium of a vehicle: rotor speeds, tilt, roll")
    p.add_argument("--vehicle", default="jin2017", help="preset (jin2017, yang2013, generic_y3) or vehicle TOML file")
    p.add_argument("--mount", choices=("free", "testbed"), default="free")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_trim)

    p = sub.add_parser("linearize", help="hover linear models (12- and 10-state) and per-channel transfer functions")
    p.add_argument("--vehicle", default="yang2013", help="preset name or vehicle TOML file")
    p.add_argument("--drag", type=nonnegative_float, help="linear drag K (N s/m) on every body axis")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_linearize)

    p = sub.add_parser("design", help="a kind's design on a vehicle: gains, poles, crossovers and margins")
    p.add_argument("what", choices=("hinf", "lqg", "pid"), help="which kind")
    p.add_argument(
        "--mount", choices=("testbed", "free"), default="testbed",
        help="testbed: the paper's design (default); free: the free-flight design",
    )  # fmt: skip
    p.add_argument("--vehicle", default="jin2017", help="preset name or vehicle TOML file (the nominal model)")
    p.add_argument(
        "--rate-hz", type=bounded(float, 1.0, strict=False, upper=1e5), default=500.0, help="control rate (Hz)"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_design)

    p = sub.add_parser("check-gains", help="gain conditions of the adaptive super-twisting controller")
    p.add_argument("--controller", choices=("adaptive_st",), default="adaptive_st")
    p.add_argument("--vehicle", default="jin2017", help="preset name or vehicle TOML file (the nominal model)")
    p.add_argument(
        "--gains", metavar="FILE",
        help="check the gains of a controller file (tricopter tune's tuned.toml) instead of the defaults",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_check_gains)


def _cmd_trim(args: argparse.Namespace) -> int:
    from ..dynamics.plant import Mount
    from ..dynamics.trim import trim

    params = load_vehicle_arg(args.vehicle)
    mount = Mount.TESTBED if args.mount == "testbed" else Mount.FREE
    op = trim(params, mount)
    if args.json:
        print(
            json.dumps(
                {
                    "omega_radps": op.omega_radps.tolist(),
                    "tilt_rad": op.tilt_rad,
                    "roll_rad": op.roll_rad,
                    "residual_norm": op.residual_norm,
                    "vehicle": params.name,
                    "mount": args.mount,
                    "spec_trim": {"omega_radps": op.spec.omega_radps.tolist(), "tilt_rad": op.spec.tilt_rad},
                }
            )
        )
        return 0
    print(f"hover trim of {params.name} ({args.mount} mount)")
    print(f"{'':10}{'full truth plant':>30}    {'spec §2.8 (no side force)':>30}")
    for i in range(op.omega_radps.size):
        full, spec = op.omega_radps[i], op.spec.omega_radps[i]
        print(
            f"omega{i + 1:<5}{kradps(full):12.5f} krad/s {rpm(full):8.0f} rpm"
            f"    {kradps(spec):12.5f} krad/s {rpm(spec):8.0f} rpm"
        )
    print(f"{'tilt':10}{deg(op.tilt_rad):15.4f} deg{'':12}    {deg(op.spec.tilt_rad):15.4f} deg")
    roll_note = "(taken by the rig)" if mount == Mount.TESTBED else "(cancels the tail side force)"
    print(f"{'roll':10}{deg(op.roll_rad):15.4f} deg {roll_note:<11}    {0.0:15.4f} deg (ignored)")
    print(f"residual  |xdot| = {op.residual_norm:.2e}")
    return 0


def _cmd_linearize(args: argparse.Namespace) -> int:
    from ..experiments import yang2013

    report = yang2013.linearize_report(load_vehicle_arg(args.vehicle), args.drag)
    print(json.dumps(report, indent=2) if args.json else yang2013.format_linearize_report(report))
    return 0


def _cmd_design(args: argparse.Namespace) -> int:
    from ..control.registry import CONTROLLER_KINDS

    params = load_vehicle_arg(args.vehicle)
    design = "paper" if args.mount == "testbed" else "free_flight"
    kind = CONTROLLER_KINDS[args.what]
    config = kind.free_flight if design == "free_flight" and kind.free_flight is not None else None
    if args.what == "hinf":
        from ..control.hinf import HinfConfig, design_hinf, design_to_dict, format_design

        result = design_hinf(params, config or HinfConfig(), args.rate_hz)
        report, text = design_to_dict(result), format_design(result)
    else:
        from ..control.design_report import design_report, format_design_report
        from ..control.lqg import LQGGains
        from ..control.pid import ChannelPIDGains

        default = ChannelPIDGains() if args.what == "pid" else LQGGains()
        report = design_report(args.what, params, config or default, args.rate_hz, design)
        text = format_design_report(report)
    print(json.dumps(report, indent=2) if args.json else text)
    return 0


def _cmd_check_gains(args: argparse.Namespace) -> int:
    from ..control.gain_check import check_gains, format_gain_check

    gains = _adaptive_gains_of_file(args.gains) if args.gains else None
    result = check_gains(load_vehicle_arg(args.vehicle), gains)
    print(json.dumps(result, indent=2) if args.json else format_gain_check(result))
    return 0


def _adaptive_gains_of_file(path: str):
    """The adaptive_st gains of a controller file (its design's defaults where it gives none)."""
    from .._schema import TableReader
    from ..control.kinds import DESIGNS
    from ..control.registry import CONTROLLER_KINDS
    from ..errors import ScenarioError, ValidationIssue
    from ..sim.scenario import read_controller_file

    tables = read_controller_file(path, option="--gains")
    issues: list[ValidationIssue] = []
    c = TableReader(tables["controller"], "controller", issues)
    kind = c.string("kind")
    if kind != "adaptive_st":
        raise TricopterError(
            f"--gains {path}: controller.kind must be 'adaptive_st' (check-gains checks its gains), got {kind!r}"
        )
    design = c.string("design", "paper", choices=DESIGNS)
    c.skip("model")
    gains = CONTROLLER_KINDS[kind].read_config(c, design) if design is not None else None
    c.finish()
    if issues:
        raise ScenarioError(issues, source=f"--gains {path}")
    return gains
