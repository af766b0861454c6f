"""Estimation errors of a run with an estimator: the truth minus the estimate, and their summary.

Position and velocity errors in W; the attitude error as the body-frame rotation vector from the
estimate to the truth, ``q_true = q_est (x) exp(dtheta)`` (the ESKF's own error state, so that it
compares with the logged ``est_sigma_theta_*``).
"""

from __future__ import annotations

import math

import numpy as np

from ..rotation import quat_conjugate, quat_from_euler, quat_multiply
from ..state import P_W, Q_WB, V_W

__all__ = ["ESTIMATE_BLOCKS", "estimation_errors", "estimation_metrics", "has_estimate"]

ESTIMATE_BLOCKS = {
    "p": ("position", "m", [f"est_p_W_{a}_m" for a in "xyz"], [f"est_sigma_p_W_{a}_m" for a in "xyz"]),
    "v": ("velocity", "m/s", [f"est_v_W_{a}_mps" for a in "xyz"], [f"est_sigma_v_W_{a}_mps" for a in "xyz"]),
    "theta": (
        "attitude",
        "rad",
        ["est_roll_rad", "est_pitch_rad", "est_yaw_rad"],
        [f"est_sigma_theta_{a}_rad" for a in "xyz"],
    ),
}
"""Each error block: its name, unit, the estimate's columns and its standard deviations' columns."""


def has_estimate(result) -> bool:
    """Whether ``result`` logged an estimator's ``est_*`` columns."""
    return "est_p_W_x_m" in result.extra_names


def _columns(result, names) -> np.ndarray:
    index = [result.extra_names.index(n) for n in names]
    return result.extra[:, index]


def estimation_errors(result) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{block: (error, sigma)}``, each ``(n, 3)``, for the blocks of :data:`ESTIMATE_BLOCKS`
    (``sigma`` NaN for an estimator without a covariance)."""
    out = {}
    for block, (_, _, est_cols, sig_cols) in ESTIMATE_BLOCKS.items():
        est, sigma = _columns(result, est_cols), _columns(result, sig_cols)
        if block == "p":
            err = result.state[:, P_W] - est
        elif block == "v":
            err = result.state[:, V_W] - est
        else:
            q_err = quat_multiply(quat_conjugate(quat_from_euler(est)), result.state[:, Q_WB])
            q_err = q_err * np.where(q_err[:, :1] < 0.0, -1.0, 1.0)  # the short way round
            vec = q_err[:, 1:]
            s = np.linalg.norm(vec, axis=1, keepdims=True)
            angle = 2.0 * np.arctan2(s, q_err[:, :1])
            err = np.where(s > 1e-12, vec * angle / np.maximum(s, 1e-300), 2.0 * vec)
        out[block] = (err, sigma)
    return out


def estimation_metrics(result, from_s: float) -> dict[str, dict[str, float]]:
    """RMS and max of each error component from ``from_s`` on, and the fraction of samples inside
    ±3σ (NaN without a covariance): ``{"p_x_m": {"rms", "max_abs", "within_3sigma"}, ...}``."""
    errors = estimation_errors(result)
    keep = result.t_s >= from_s
    out: dict[str, dict[str, float]] = {}
    for block, (err, sigma) in errors.items():
        unit = ESTIMATE_BLOCKS[block][1].replace("/", "p")
        for i, axis in enumerate("xyz"):
            e, s = err[keep, i], sigma[keep, i]
            inside = float(np.mean(np.abs(e) <= 3.0 * s)) if e.size and np.all(np.isfinite(s)) else math.nan
            out[f"{block}_{axis}_{unit}"] = {
                "rms": float(np.sqrt(np.mean(e**2))) if e.size else math.nan,
                "max_abs": float(np.max(np.abs(e))) if e.size else math.nan,
                "within_3sigma": inside,
            }
    return out
