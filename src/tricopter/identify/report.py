"""What ``tricopter identify`` writes: ``vehicle.toml`` (a vehicle file ``run`` and ``sitl`` take),
``identification.json``, ``heldout.parquet``, ``report.md`` and the figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..outputs import jsonable, write_bytes_atomic, write_text_atomic
from .figures import plot_estimates, plot_heldout, plot_residuals
from .fit import CHANNELS, Identification
from .flight_log import FlightLog

__all__ = ["IDENTIFIED_FILE", "identification_summary", "write_outputs"]

IDENTIFIED_FILE = "vehicle.toml"
_UNITS = {"gyro": "rad/s", "accel": "m/s²"}


def identification_summary(ident: Identification, log: FlightLog) -> dict[str, Any]:
    """The ``identification.json`` content."""
    return {
        "log": log.source,
        "duration_s": log.duration_s,
        "airborne_s": log.airborne_s,
        "excitation": list(log.excitation),
        "start_vehicle": ident.start.name,
        "mass_kg": ident.vehicle.mass_kg,
        "estimates": {
            e.name: {
                "key": e.key,
                "unit": e.unit,
                "value": e.value,
                "sigma": e.sigma if math.isfinite(e.sigma) else None,
                "sigma_statistical": e.sigma_statistical if math.isfinite(e.sigma) else None,
                "sigma_model": e.sigma_model,
                "start": e.start,
                "determined": e.determined,
            }
            for e in ident.estimates
        },
        "correlation": {
            "names": [e.name for e in ident.estimates if e.determined],
            "matrix": ident.correlation.tolist(),
        },
        "gyro_bias_B_radps": ident.gyro_bias_B_radps.tolist(),
        "accel_bias_B_mps2": ident.accel_bias_B_mps2.tolist(),
        "input_delay_s": ident.input_delay_s,
        "input_delay_sigma_s": ident.input_delay_sigma_s,
        "servo_delay_s": ident.servo_delay_s,
        "servo_delay_sigma_s": ident.servo_delay_sigma_s,
        "residual_rms": dict(zip(CHANNELS, ident.channel_sigma.tolist(), strict=True)),
        "vaf_fit_pct": ident.vaf_fit_pct,
        "vaf_heldout_pct": ident.vaf_heldout_pct,
        "vaf_heldout_start_pct": ident.vaf_heldout_start_pct,
        "segment_s": ident.segment_s,
        "n_fit_segments": ident.n_fit_segments,
        "n_heldout_segments": ident.n_heldout_segments,
        "flights_of_the_log": ident.evaluations,
        "elapsed_s": ident.elapsed_s,
    }


def _vehicle_toml(ident: Identification, log: FlightLog, command: str) -> str:
    import tomli_w

    lines = [
        f"identified by tricopter identify from {log.source}",
        f"start: vehicle {ident.start.name!r} (its mass, geometry and limits kept); {command}",
    ]
    for e in ident.estimates:
        if e.determined:
            lines.append(f"{e.key} = {e.value:.5g} +- {2 * e.sigma:.2g} (2 sigma) {e.unit}")
        else:
            lines.append(f"{e.key} = {e.value:.5g}: not determined by this log (the start's value)")
    table = ident.vehicle.to_table()
    table["name"] = f"{ident.start.name}_identified"
    table["description"] = f"{ident.start.name} identified from {Path(log.source).name}"
    return "".join(f"# {line}\n" for line in lines) + tomli_w.dumps(jsonable(table))


def _model_error(ident: Identification) -> str:
    """The report's words on the model-error part of the intervals, if the log's kind has one."""
    parts = [
        f"{e.name} {100 * e.sigma_model / e.value:.2g} %" for e in ident.estimates if e.determined and e.sigma_model
    ]
    if not parts:
        return ""
    return (
        ", with the model error of reading this kind of log added (1σ, relative: "
        + ", ".join(parts)
        + "; docs/identify.md says how it was measured)"
    )


def _report(ident: Identification, log: FlightLog, figures: list[str], command: str) -> str:
    rows = []
    for e in ident.estimates:
        if e.determined:
            est = f"{e.value:.5g} ± {2 * e.sigma:.2g}"
            rel = f"{100 * e.relative_2sigma:.2g} %"
        else:
            est, rel = f"{e.value:.5g} (kept)", "not determined"
        change = f"{100 * (e.value / e.start - 1):+.1f} %" if e.start else "—"
        rows.append(f"| {e.name} | `{e.key}` | {e.unit} | {e.start:.5g} | {est} | {rel} | {change} |")
    names = [e.name for e in ident.estimates if e.determined]
    corr = ident.correlation
    strong = [
        f"{names[i]}–{names[j]} {corr[i, j]:+.2f}"
        for i in range(len(names))
        for j in range(i + 1, len(names))
        if abs(corr[i, j]) >= 0.9
    ]
    vaf = "\n".join(
        f"| {c} | {_UNITS[c.split('_')[0]]} | {ident.channel_sigma[i]:.3g} | {ident.vaf_fit_pct[c]:.2f} "
        f"| {ident.vaf_heldout_pct[c]:.2f} | {ident.vaf_heldout_start_pct[c]:.2f} |"
        for i, c in enumerate(CHANNELS)
    )
    undetermined = [e.name for e in ident.estimates if not e.determined]
    said = (
        f"Not determined by this log (kept at the start's value): {', '.join(undetermined)}."
        if undetermined
        else "Every unknown is determined by this log."
    )
    excitation = "; ".join(log.excitation) or "not said"
    return f"""# Identification of {ident.start.name} from `{Path(log.source).name}`

`{command}`

The log: {log.duration_s:.1f} s, {log.airborne_s:.1f} s in the air; excitation: {excitation}.
Fitted by output error on the truth plant ({ident.n_fit_segments} segments of {ident.segment_s:g} s, each
restarted from the log's attitude, velocity and rates; {ident.n_heldout_segments} more held out), in
{ident.elapsed_s:.1f} s ({ident.evaluations} flights of the log). Mass {ident.vehicle.mass_kg:g} kg, geometry and
limits are the start's: the thrust coefficient is determined as thrust per mass, the inertias through it.

## Estimates (± 2σ)

| unknown | key | unit | start | estimate | 2σ / value | change |
|---|---|---|---|---|---|---|
{chr(10).join(rows)}

{said}
The intervals are the larger of the Cramér–Rao bound and a sandwich estimate over groups of segments (residuals
correlated in time are not counted as independent samples){_model_error(ident)}. Strong correlations (|r| ≥ 0.9):
{", ".join(strong) if strong else "none"}.

IMU biases found: gyro {np.array2string(ident.gyro_bias_B_radps, precision=4)} rad/s, accelerometer
{np.array2string(ident.accel_bias_B_mps2, precision=3)} m/s² (body FLU); the commands reach the plant
{1e3 * ident.input_delay_s:.1f} ± {2e3 * ident.input_delay_sigma_s:.1f} ms after the log says (ESC and servo
latency, the log's timing), the servo's {1e3 * ident.servo_delay_s:.1f} ± {2e3 * ident.servo_delay_sigma_s:.1f} ms
after that.

## Fit per channel (VAF, %)

| channel | unit | residual RMS | fitted segments | held-out segments | the start vehicle, held out |
|---|---|---|---|---|---|
{vaf}

## Figures

{chr(10).join(f"- `{f}`" for f in figures)}

Fly the identified vehicle: `[vehicle] file = "{IDENTIFIED_FILE}"` in a scenario, or
`tricopter sitl params SCENARIO` with it for ArduPilot's parameters.
"""


def write_outputs(ident: Identification, log: FlightLog, out: Path, command: str) -> list[Path]:
    """Write everything into ``out`` (created); the paths written."""
    import json

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / IDENTIFIED_FILE, out / "identification.json", out / "heldout.parquet"]
    write_text_atomic(paths[0], _vehicle_toml(ident, log, command))
    write_text_atomic(
        paths[1], json.dumps(jsonable(identification_summary(ident, log)), indent=2, allow_nan=False) + "\n"
    )
    h = ident.heldout
    frame = {"t_s": h["t_s"], "segment": h["segment"]}
    for i, c in enumerate(CHANNELS):
        frame[f"measured_{c}"] = h["measured"][:, i]
        frame[f"simulated_{c}"] = h["simulated"][:, i]
        frame[f"start_{c}"] = h["start"][:, i]
    import io

    buffer = io.BytesIO()
    pd.DataFrame(frame).to_parquet(buffer, index=False)
    write_bytes_atomic(paths[2], buffer.getvalue())
    figures = [
        plot_heldout(ident, out / "heldout.png"),
        plot_residuals(ident, out / "residuals.png"),
        plot_estimates(ident, out / "estimates.png"),
    ]
    paths += figures
    report = out / "report.md"
    write_text_atomic(report, _report(ident, log, [f.name for f in figures], command))
    return [*paths, report]
