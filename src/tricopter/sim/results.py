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
    extra : numpy.ndarray, shape (n, len(extra_names))
        Further logged channels: the flight sensors' latest samples (``imu_*``, ``baro_*``...), the
        estimator's estimate and standard deviations (``est_*``); none with the test bed's sensors.
    extra_names : tuple of str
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
    extra: np.ndarray | None = None
    extra_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.extra is None:
            object.__setattr__(self, "extra", np.zeros((self.t_s.shape[0], 0)))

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
            (self.extra_names, self.extra),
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
            "signal_names": list(self.signal_names),
            "extra_names": list(self.extra_names),
            "metrics": self.metrics,
            "scenario": self.scenario,
        }

    def save(self, out_dir: str | Path) -> Path:
        """Write ``timeseries.parquet`` and ``summary.json`` into ``out_dir`` (created), each
        through a temporary file and a rename (never half a file)."""
        import io

        from ..outputs import jsonable, write_bytes_atomic, write_text_atomic

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        buffer = io.BytesIO()
        self.to_dataframe().to_parquet(buffer, index=False)
        write_bytes_atomic(out / TIMESERIES_FILE, buffer.getvalue())
        write_text_atomic(out / SUMMARY_FILE, json.dumps(jsonable(self.summary()), indent=2, allow_nan=False) + "\n")
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> SimResult:
        """Read back what :meth:`save` wrote.

        Raises
        ------
        ResultsError
            If the directory does not exist, is not one :meth:`save` wrote, or holds a damaged
            (truncated, not JSON, inconsistent) file; the message names the file and the reason.
        """
        out = Path(out_dir)
        summary = _read_summary(out)
        df = _read_timeseries(out / TIMESERIES_FILE)
        names = tuple(summary["signal_names"])
        extra_names = tuple(summary.get("extra_names", ()))
        needed = [
            "t_s",
            *STATE_NAMES,
            *MEAS_NAMES,
            *REF_NAMES,
            *(f"cmd_{n}" for n in INPUT_NAMES),
            *(f"applied_{n}" for n in INPUT_NAMES),
            *EXT_NAMES,
            *(f"ctrl_{n}" for n in names),
            *extra_names,
        ]
        missing = [c for c in needed if c not in df.columns]
        if missing:
            more = " ..." if len(missing) > 6 else ""
            raise _damaged(out / TIMESERIES_FILE, f"lacks the columns {missing[:6]}{more}")
        t = df["t_s"].to_numpy() if np.issubdtype(df["t_s"].dtype, np.number) else None
        t_end = float(summary["t_end_s"])
        if t is None or not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
            raise _damaged(out / TIMESERIES_FILE, "its t_s column is not a finite increasing time")
        if len(t) and not (0.0 <= t[0] and t[-1] <= t_end * (1.0 + 1e-9) + 1e-9):
            raise _damaged(out / TIMESERIES_FILE, f"its times [{t[0]:g}, {t[-1]:g}] s leave [0, t_end_s = {t_end:g}]")
        if len(df) != summary["n_samples"]:
            raise _damaged(
                out / TIMESERIES_FILE, f"has {len(df)} rows where {SUMMARY_FILE} says {summary['n_samples']}"
            )

        def take(cols) -> np.ndarray:
            try:
                return df[list(cols)].to_numpy(dtype=float).reshape(len(df), len(cols))
            except (TypeError, ValueError) as exc:
                raise _damaged(out / TIMESERIES_FILE, f"holds non-numeric data ({exc})") from None

        return cls(
            t_s=take(["t_s"])[:, 0],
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
            extra=take(extra_names),
            extra_names=extra_names,
        )


_SUMMARY_TYPES: dict[str, tuple[type, ...]] = {
    "termination_reason": (str,),
    "t_end_s": (int, float),
    "n_samples": (int,),
    "signal_names": (list,),
    "scenario": (dict,),
    "metrics": (dict,),
    "version": (str,),
}


def _damaged(path: Path, why: str):
    from ..errors import ResultsError

    return ResultsError(f"{path} is damaged: {why}")


def _read_summary(out: Path) -> dict[str, Any]:
    from ..errors import ResultsError

    try:
        return _read_summary_at(out)
    except (OSError, ValueError) as exc:  # a name too long, a symlink loop, a NUL in the path
        if isinstance(exc, ResultsError):
            raise
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ResultsError(f"cannot read {str(out)!r}: {reason}") from None


def _read_summary_at(out: Path) -> dict[str, Any]:
    from ..errors import ResultsError

    if not out.exists():
        raise ResultsError(f"{out} does not exist")
    if not out.is_dir():
        raise ResultsError(f"{out} is a file, not a results directory")
    missing = [n for n in (SUMMARY_FILE, TIMESERIES_FILE) if not (out / n).is_file()]
    if missing:
        hint = ""
        if any((out / c / SUMMARY_FILE).is_file() for c in (p.name for p in out.iterdir() if p.is_dir())):
            hint = (
                " (it holds run directories: give one of them, e.g. "
                + next(str(p) for p in sorted(out.iterdir()) if (p / SUMMARY_FILE).is_file())
                + ")"
            )
        raise ResultsError(
            f"{out} holds no {' and no '.join(missing)}: not a results directory of 'tricopter run'{hint}"
        )
    path = out / SUMMARY_FILE
    try:
        summary = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise _damaged(path, "not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise _damaged(path, f"not JSON ({exc})") from None
    except RecursionError:
        raise _damaged(path, "nested too deeply to be a summary") from None
    except OSError as exc:
        raise ResultsError(f"cannot read {path}: {exc.strerror or exc}") from None
    if not isinstance(summary, dict):
        raise _damaged(path, "not a JSON object")
    for key, types in _SUMMARY_TYPES.items():
        value = summary.get(key)
        if not isinstance(value, types) or isinstance(value, bool):
            raise _damaged(path, f"{key!r} is missing or not a {types[0].__name__}")
    if not all(isinstance(n, str) for n in summary["signal_names"]):
        raise _damaged(path, "'signal_names' holds a value that is not a string")
    extra = summary.get("extra_names", [])
    if not isinstance(extra, list) or not all(isinstance(n, str) for n in extra):
        raise _damaged(path, "'extra_names' is not a list of strings")
    t_end = summary["t_end_s"]
    if not (isinstance(t_end, float) or abs(t_end) < 2**53) or not 0.0 <= float(t_end) <= MAX_T_END_S:
        shown = t_end if len(str(t_end)) < 30 else f"a number of {len(str(t_end))} digits"
        raise _damaged(path, f"'t_end_s' must be in [0, {MAX_T_END_S:g}], got {shown}")
    if not 0 <= summary["n_samples"] < 2**53:
        raise _damaged(path, f"'n_samples' must be a count, got {summary['n_samples']}")
    if not isinstance(summary["scenario"].get("description", ""), str):
        raise _damaged(path, "'scenario.description' is not a string")
    return summary


MAX_T_END_S = 1e6
"""Longest run a scenario may ask for (``duration_s``), so the largest ``t_end_s`` of a result."""


def _read_timeseries(path: Path) -> pd.DataFrame:
    import pyarrow as pa

    try:
        return pd.read_parquet(path)
    except (OSError, ValueError, pa.ArrowException) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise _damaged(path, f"not a readable Parquet file ({first})") from None
