"""Position-tracking metrics of a run with a trajectory: the TRUE position against the trajectory.

From ``from_s`` on (a stated settling time) and, for a mission, until its descent reaches the
ground (after it the reference goes on below the ground while the vehicle sits on it):

``rms_pos_m``, ``max_pos_m``, ``p95_pos_m``
    RMS, largest and 95th percentile of the distance ``|p_true - p_ref|``.
``mean_offset_m``
    The length of the mean error vector: a steady offset (the part an integrator or a lean should
    remove), as opposed to the scatter around it.
``rms_est_err_m``
    RMS of ``|p_estimate - p_true|``: how much of the error the estimator causes.
``max_tilt_deg``
    The largest tilt of the body z axis from the vertical.
``termination_reason``
    How the run ended.

A mission adds ``touchdown_speed_mps`` (the downward speed at the last arrival on the ground, from
the plant's contact) and ``final_error_m`` (the distance from where the vehicle came to rest to
the landing point), and ``landed`` (whether the landing was detected and the motors idled).
"""

from __future__ import annotations

import math

import numpy as np

from ..state import P_W, Q_WB

__all__ = ["has_trajectory", "position_errors", "tracking_position_metrics"]


def has_trajectory(result) -> bool:
    """Whether ``result`` logged a trajectory (a run with the position loop)."""
    return "traj_p_W_x_m" in result.extra_names


def _column(result, name: str) -> np.ndarray:
    return result.extra[:, result.extra_names.index(name)]


def position_errors(result) -> tuple[np.ndarray, np.ndarray]:
    """``(p_true - p_ref, p_estimate - p_true)``, each ``(rows, 3)`` (m, W)."""
    p_ref = np.column_stack([_column(result, f"traj_p_W_{a}_m") for a in "xyz"])
    p_true = result.state[:, P_W]
    return p_true - p_ref, result.measurement[:, 6:9] - p_true


def tilt_deg(result) -> np.ndarray:
    """The angle between the body z axis and the world's vertical at every row (deg)."""
    q = result.state[:, Q_WB]
    # R_WB[2, 2] = 1 - 2 (qx^2 + qy^2)
    c = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def tracking_position_metrics(
    result, from_s: float, until_s: float = math.inf, land_point_m: tuple[float, float, float] | None = None
) -> dict:
    """The metrics of the module docstring over ``from_s <= t < until_s`` (``land_point_m``: a
    mission's landing point, for ``final_error_m`` and ``touchdown_speed_mps``)."""
    err, est = position_errors(result)
    t = result.t_s
    sel = (t >= from_s) & (t < until_s)
    out: dict = {"termination_reason": result.termination, "from_s": float(from_s)}
    if math.isfinite(until_s):
        out["until_s"] = float(until_s)
    if not np.any(sel):
        out.update(dict.fromkeys(("rms_pos_m", "max_pos_m", "p95_pos_m", "mean_offset_m", "rms_est_err_m"), None))
    else:
        d = np.linalg.norm(err[sel], axis=1)
        out["rms_pos_m"] = float(np.sqrt(np.mean(d * d)))
        out["max_pos_m"] = float(np.max(d))
        out["p95_pos_m"] = float(np.percentile(d, 95.0))
        out["mean_offset_m"] = float(np.linalg.norm(np.mean(err[sel], axis=0)))
        e = np.linalg.norm(est[sel], axis=1)
        out["rms_est_err_m"] = float(np.sqrt(np.mean(e * e)))
    out["max_tilt_deg"] = float(np.max(tilt_deg(result)[sel])) if np.any(sel) else None
    if land_point_m is not None:
        contact = result.metrics.get("contact", {})
        out["touchdown_speed_mps"] = contact.get("touchdown_speed_mps")
        out["touchdowns"] = contact.get("touchdowns")
        out["final_error_m"] = float(np.linalg.norm(result.state[-1, P_W] - np.asarray(land_point_m)))
        landed = _column(result, "pos_ctrl_landed")
        out["landed"] = bool(landed[-1] > 0.5)
        out["landed_at_s"] = float(t[np.argmax(landed > 0.5)]) if out["landed"] else None
    return out
