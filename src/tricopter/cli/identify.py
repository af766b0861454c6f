"""``tricopter identify``: the model of a vehicle from its flight log (an ArduPilot DataFlash log
or a run directory), with its uncertainty, as a vehicle file."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import TricopterError
from .common import EXIT_ELSEWHERE, EXIT_OK, bounded, command_line, note

__all__ = ["register"]


def register(sub) -> None:
    """Add ``identify`` to the command's sub-parsers."""
    p = sub.add_parser(
        "identify",
        help="identify a vehicle from a flight log (ArduPilot .BIN or a run directory): vehicle.toml, report.md, "
        "figures",
        description="tricopter identify LOG --out DIR: fits the truth plant's thrust and reaction coefficients, "
        "inertias, motor and servo time constants and drag to the log's IMU by output error (docs/identify.md), "
        "with 2-sigma intervals; writes DIR/vehicle.toml (a vehicle file run and sitl take), report.md, "
        "identification.json, heldout.parquet and figures.",
    )
    p.add_argument("log", help="an ArduPilot DataFlash log (.BIN) or a run directory (tricopter run ... --out DIR)")
    p.add_argument("--out", required=True, help="directory for vehicle.toml, report.md and the figures")
    p.add_argument(
        "--vehicle",
        help="the vehicle to start from: a preset or a vehicle file; its mass, geometry and limits are kept "
        "(default: a run's own preset; required for a DataFlash log)",
    )
    p.add_argument(
        "--mass-kg",
        type=bounded(float, 0.0, strict=True, upper=1000.0),
        help="the vehicle's mass (default: the start vehicle's)",
    )
    p.add_argument(
        "--segment-s",
        type=bounded(float, 0.2, strict=False, upper=10.0),
        default=1.0,
        help="length of the fitted segments (s, default 1)",
    )
    p.add_argument(
        "--imu",
        choices=("auto", "IMU", "SIDD"),  # tricopter.identify.dataflash.IMU_SOURCES (not imported: startup time)
        default="auto",
        help="a DataFlash log's IMU messages: IMU when logged every loop (IMU_FAST), else SystemID's SIDD (auto, "
        "the default), or the one named",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_identify)


def _cmd_identify(args: argparse.Namespace) -> int:
    from ..identify import identify, read_log
    from ..identify.report import IDENTIFIED_FILE, write_outputs
    from ..outputs import check_output_dir, save_with_fallback
    from .common import load_vehicle_arg

    given = load_vehicle_arg(args.vehicle) if args.vehicle else None
    if given is None and not Path(args.log).is_dir():
        raise TricopterError(
            f"--vehicle is needed for {args.log}: a DataFlash log does not say which vehicle flew (a preset or a "
            "vehicle file)"
        )
    log = read_log(args.log, given, args.imu)
    start = given if given is not None else load_vehicle_arg(log.vehicle_preset or "")
    if args.mass_kg is not None:
        start = start.replace(mass_kg=args.mass_kg)
    out = check_output_dir(args.out)
    say = (lambda text: None) if args.quiet else note
    say(f"identifying {start.name} from {args.log}: {log.duration_s:.1f} s, {log.airborne_s:.1f} s in the air")
    ident = identify(log, start, segment_s=args.segment_s, progress=say)
    command = command_line()
    where, paths, problem = save_with_fallback(lambda d: write_outputs(ident, log, d, command), out, "identify")
    for e in ident.estimates:
        text = f"{e.value:.5g} ± {2 * e.sigma:.2g} (2σ)" if e.determined else f"{e.value:.5g} (not determined; kept)"
        print(f"  {e.name:10s} {text} {e.unit}  [start {e.start:.5g}]")
    print(f"  input delay {1e3 * ident.input_delay_s:.1f} ± {2e3 * ident.input_delay_sigma_s:.1f} ms (2σ), the "
          f"servo's {1e3 * ident.servo_delay_s:.1f} ± {2e3 * ident.servo_delay_sigma_s:.1f} ms after it")  # fmt: skip
    vaf = ident.vaf_heldout_pct
    print(f"  held-out VAF: roll rate {vaf['gyro_x']:.1f} %, pitch rate {vaf['gyro_y']:.1f} %, "
          f"yaw rate {vaf['gyro_z']:.1f} %, "
          f"vertical specific force {vaf['accel_z']:.1f} %")  # fmt: skip
    print(f'wrote {len(paths)} files under {where}; fly it: [vehicle] file = "{Path(where) / IDENTIFIED_FILE}"')
    if problem:
        note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_OK
