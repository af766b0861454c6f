"""The ``tricopter linearize`` report: the 12- and 10-state hover models and the channel plants.

:func:`linearize_report` gathers them as data (the ``--json`` output) and
:func:`format_linearize_report` prints them as text.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control

from ...params import VehicleParams
from .models import (
    CHANNELS,
    HOVER_STATE_NAMES,
    VIRTUAL_INPUT_NAMES,
    _to_ten_state,
    _with_drag,
    channel_plants,
    virtual_input_model,
)
from .polynomials import _tf_str

__all__ = ["format_linearize_report", "linearize_report"]


def _ss_dict(sys: control.StateSpace) -> dict[str, Any]:
    return {
        "states": list(sys.state_labels),
        "inputs": list(sys.input_labels),
        "outputs": list(sys.output_labels),
        "A": sys.A.tolist(),
        "B": sys.B.tolist(),
        "C": sys.C.tolist(),
        "D": sys.D.tolist(),
    }


def linearize_report(params: VehicleParams, K: float | None = None) -> dict[str, Any]:
    """Data of ``tricopter linearize``: the 12- and 10-state hover models and the channel plants.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.
    K : float, optional
        Linear drag (N s/m); ``None`` keeps the vehicle's own.

    Returns
    -------
    dict
        ``vehicle``, ``drag_K_Nspm``, ``model`` and ``ten_state`` (each with ``states``,
        ``inputs``, ``outputs``, ``A``, ``B``, ``C``, ``D`` as nested lists) and
        ``transfer_functions``: channel → ``{"input", "output", "num", "den", "text"}``.
    """
    p = _with_drag(params, K)
    sys = virtual_input_model(p)
    tfs = channel_plants(p)
    return {
        "vehicle": params.name,
        "drag_K_Nspm": list(p.drag.linear_Nspm),
        "model": _ss_dict(sys),
        "ten_state": _ss_dict(_to_ten_state(sys)),
        "transfer_functions": {
            name: {
                "input": VIRTUAL_INPUT_NAMES[CHANNELS[name].input_index],
                "output": HOVER_STATE_NAMES[CHANNELS[name].output_index],
                "num": tf.num[0][0].tolist(),
                "den": tf.den[0][0].tolist(),
                "text": _tf_str(tf),
            }
            for name, tf in tfs.items()
        },
    }


def _matrix_str(name: str, M: Sequence[Sequence[float]], rows: Sequence[str], cols: Sequence[str]) -> list[str]:
    width = 9
    lines = [f"{name} ({len(M)}x{len(M[0]) if M else 0}), columns: {', '.join(cols)}"]
    for r, row in zip(rows, M, strict=True):
        cells = "".join(f"{v:>{width}.4g}" if v != 0.0 else f"{'0':>{width}}" for v in row)
        lines.append(f"  {cells}   {r}")
    return lines


def format_linearize_report(report: dict[str, Any]) -> str:
    """Human-readable text of :func:`linearize_report`.

    Parameters
    ----------
    report : dict
        The output of :func:`linearize_report`.

    Returns
    -------
    str
    """
    lines = [
        f"Hover model of {report['vehicle']} (level hover, linear drag K = {report['drag_K_Nspm']} N s/m)",
        "",
    ]
    for key, title in (("model", "12-state model"), ("ten_state", "10-state model (paper eq. 14 layout)")):
        m = report[key]
        lines.append(f"{title}: states {', '.join(m['states'])}")
        lines.append(f"inputs {', '.join(m['inputs'])}; outputs {', '.join(m['outputs'])}")
        for mat, rows, cols in (
            ("A", m["states"], m["states"]),
            ("B", m["states"], m["inputs"]),
            ("C", m["outputs"], m["states"]),
            ("D", m["outputs"], m["inputs"]),
        ):
            lines += _matrix_str(mat, m[mat], rows, cols)
        lines.append("")
    lines.append("Transfer functions:")
    for name, tf in report["transfer_functions"].items():
        lines.append(f"  {CHANNELS[name].label:>6}  ({tf['output']} / {tf['input']}) = {tf['text']}")
    return "\n".join(lines)
