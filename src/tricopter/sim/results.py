"""Typed simulation results with fixed-shape arrays, a DataFrame view, and Parquet/JSON files."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..references.setpoint import REF_NAMES
from ..rotation import euler_from_quat
from ..sensors.suite import MEAS_NAMES
from ..state import EXT_NAMES, INPUT_NAMES, Q_WB, STATE_NAMES

__all__ = ["SUMMARY_FILE", "TIMESERIES_FILE", "SimResult"]

TIMESERIES_FILE = "timeseries.parquet"
SUMMARY_FILE = "summary.json"
_EULER_NAMES = ("roll_rad", "pitch_rad", "yaw_rad")


@dataclass(frozen=True)
class SimResult:
    """Everything that happened in one run, logged once per control period.

    All arrays share the first axis ``n`` (samples); the last row is the final state.

    Attributes
    ----------
    t_s : numpy.ndarray, shape (n,)
    state : numpy.ndarray, shape (n, STATE_SIZE)
        True state (``tricopter.state`` layout).
    measurement : numpy.ndarray, shape (n, MEAS_SIZE)
    reference : numpy.ndarray, shape (n, REF_SIZE)
    command : numpy.ndarray, shape (n, INPUT_SIZE)
        The controller's actuator command.
    applied : numpy.ndarray, shape (n, INPUT_SIZE)
        The command after the plant's actuator limits (what the lags are driven towards).
    external : numpy.ndarray, shape (n, EXT_SIZE)
        Disturbance force and torque (B) and wind (W) at the sample.
    signals : numpy.ndarray, shape (n, len(signal_names))
        The controller's logged internals.
    signal_names : tuple of str
    termination : str
        ``"completed"`` or the reason the run stopped early.
    t_end_s : float
    seed : int or None
    scenario : dict
        The scenario as resolved (for the summary).
    metrics : dict
    version : str
    backend : str
        ``"python"`` or ``"numba"`` (which loop produced it).
    """

    t_s: np.ndarray
    state: np.ndarray
    measurement: np.ndarray
    reference: np.ndarray
    command: np.ndarray
    applied: np.ndarray
    external: np.ndarray
    signals: np.ndarray
    signal_names: tuple[str, ...]
    termination: str
    t_end_s: float
    seed: int | None = None
    scenario: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    version: str = ""
    backend: str = "python"

    def with_metadata(self, **changes: Any) -> SimResult:
        """A copy with some metadata fields replaced."""
        return dataclasses.replace(self, **changes)

    @property
    def euler_rad(self) -> np.ndarray:
        """True Z-Y-X Euler angles ``[roll, pitch, yaw]``, shape (n, 3)."""
        return euler_from_quat(self.state[:, Q_WB])

    @property
    def completed(self) -> bool:
        return self.termination == "completed"

    def to_dataframe(self) -> pd.DataFrame:
        """One row per sample, unit-suffixed columns (``p_W_z_m``, ``roll_rad``, ``cmd_omega1_radps``...)."""
        cols = {"t_s": self.t_s}
        for names, data in (
            (STATE_NAMES, self.state),
            (_EULER_NAMES, self.euler_rad),
            (MEAS_NAMES, self.measurement),
            (REF_NAMES, self.reference),
            (tuple(f"cmd_{n}" for n in INPUT_NAMES), self.command),
            (tuple(f"applied_{n}" for n in INPUT_NAMES), self.applied),
            (EXT_NAMES, self.external),
            (tuple(f"ctrl_{n}" for n in self.signal_names), self.signals),
        ):
            for i, name in enumerate(names):
                cols[name] = data[:, i]
        return pd.DataFrame(cols)

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` content."""
        return {
            "termination_reason": self.termination,
            "t_end_s": self.t_end_s,
            "n_samples": int(self.t_s.size),
            "seed": self.seed,
            "version": self.version,
            "backend": self.backend,
            "signal_names": list(self.signal_names),
            "metrics": self.metrics,
            "scenario": self.scenario,
        }

    def save(self, out_dir: str | Path) -> Path:
        """Write ``timeseries.parquet`` and ``summary.json`` into ``out_dir`` (created)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        self.to_dataframe().to_parquet(out / TIMESERIES_FILE, index=False)
        (out / SUMMARY_FILE).write_text(json.dumps(_jsonable(self.summary()), indent=2, allow_nan=False) + "\n")
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> SimResult:
        """Read back what :meth:`save` wrote."""
        out = Path(out_dir)
        summary = json.loads((out / SUMMARY_FILE).read_text())
        df = pd.read_parquet(out / TIMESERIES_FILE)
        names = tuple(summary["signal_names"])

        def take(cols) -> np.ndarray:
            return df[list(cols)].to_numpy(dtype=float).reshape(len(df), len(cols))

        return cls(
            t_s=df["t_s"].to_numpy(dtype=float),
            state=take(STATE_NAMES),
            measurement=take(MEAS_NAMES),
            reference=take(REF_NAMES),
            command=take([f"cmd_{n}" for n in INPUT_NAMES]),
            applied=take([f"applied_{n}" for n in INPUT_NAMES]),
            external=take(EXT_NAMES),
            signals=take([f"ctrl_{n}" for n in names]),
            signal_names=names,
            termination=summary["termination_reason"],
            t_end_s=float(summary["t_end_s"]),
            seed=summary["seed"],
            scenario=summary["scenario"],
            metrics=summary["metrics"],
            version=summary["version"],
            backend=summary.get("backend", "python"),
        )


def _jsonable(value: Any) -> Any:
    """Turn numpy scalars/arrays and non-finite floats into JSON-safe values (NaN -> null)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if np.isfinite(f) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
