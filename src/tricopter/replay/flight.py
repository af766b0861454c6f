"""A run's flight as a replay sees it: :func:`load_flight`.

Any results directory that :meth:`tricopter.sim.results.SimResult.save` wrote (``tricopter run``,
each controller's directory of ``tricopter reproduce``, each segment of ``tricopter sitl``, and
``tricopter sweep-run``) is read back, its vehicle resolved from the scenario it flew, and its time
decimated to the viewing rate: frame ``k`` shows the last logged sample at or before
``from_s + k * speed / fps`` (``speed`` 1 is real time, 0.25 four times slower). The frame times
are computed in one place, :func:`frame_times`, which refuses more than :data:`MAX_FRAMES`
before anything is drawn (every format: GIF, MP4 and the Rerun recording).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ParameterError, ResultsError, ScenarioError
from ..params import VehicleParams
from ..rotation import wrap_angle
from ..sim.results import SimResult
from ..state import EXT_TORQUE_B, EXT_WIND_W, OMEGA, P_W, Q_WB, TILT, V_W

__all__ = ["MAX_FRAMES", "Flight", "frame_times", "load_flight", "resolve_vehicle"]

_SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"

MAX_FRAMES = 6000
"""The most frames one replay holds: four minutes at 25 frames/s (the whole 200 s Jin & Xian
experiment at 25 frames/s fits). Matplotlib draws about ten GIF frames a second and a GIF keeps
every frame in memory until it is written (0.3 MB each at 720 x 405 px as palette images: 1.8 GB
at the bound), so a bound is what stands between a mistyped ``--speed 1e-9`` and hours of drawing
or a machine out of memory."""


@dataclass(frozen=True)
class Flight:
    """The frames of a replay.

    Attributes
    ----------
    t_s : numpy.ndarray, shape (k,)
        Each frame's time (the sample shown).
    p_W_m, v_W_mps : numpy.ndarray, shape (k, 3)
    q_WB : numpy.ndarray, shape (k, 4)
        ``[w, x, y, z]``, body FLU to world ENU.
    euler_rad : numpy.ndarray, shape (k, 3)
    tilt_rad : numpy.ndarray, shape (k,)
        The tail rotor's tilt (true servo state).
    omega_radps, thrust_N : numpy.ndarray, shape (k, 3)
        True rotor speeds and their thrusts ``b w^2`` (the true vehicle's ``b``).
    wind_W_mps : numpy.ndarray, shape (k, 3)
    torque_B_Nm : numpy.ndarray, shape (k, 3)
        The disturbance torque (pushes, fans) in B.
    path_t_s : numpy.ndarray, shape (n,)
    path_W_m : numpy.ndarray, shape (n, 3)
        Every logged sample's time and position in the window (the trail).
    reference_W_m : numpy.ndarray or None, shape (n, 3)
        The trajectory's position over the window, when the run had one.
    series : dict of str to numpy.ndarray
        Time series at the frames for the plots (attitude, altitude, rotor speeds, tilt, errors).
    vehicle : VehicleParams
    fps, speed : float
    source : str
    termination : str
    """

    t_s: np.ndarray
    p_W_m: np.ndarray
    v_W_mps: np.ndarray
    q_WB: np.ndarray
    euler_rad: np.ndarray
    tilt_rad: np.ndarray
    omega_radps: np.ndarray
    thrust_N: np.ndarray
    wind_W_mps: np.ndarray
    torque_B_Nm: np.ndarray
    path_t_s: np.ndarray
    path_W_m: np.ndarray
    reference_W_m: np.ndarray | None
    series: dict[str, np.ndarray]
    vehicle: VehicleParams
    fps: float
    speed: float
    source: str
    termination: str

    @property
    def n_frames(self) -> int:
        return int(self.t_s.size)


def resolve_vehicle(result: SimResult, run_dir: Path, scenario: str | Path | None = None) -> VehicleParams:
    """The TRUE vehicle of a run: from ``scenario`` (a scenario file) if given, else from the scenario
    table in its ``summary.json`` (a vehicle file it names is looked for beside the run, in the
    current directory and in ``scenarios/``); a sweep run's sampled factors applied.

    Raises
    ------
    ResultsError
        When neither works (the message says to pass ``--scenario``), or the summary's factors are
        damaged.
    ScenarioError
        ``scenario`` cannot be read or is invalid; its source is ``--scenario FILE``.
    """
    from ..sim.batch import apply_factors
    from ..sim.scenario import load_scenario, scenario_from_table

    factors = _factors(result, run_dir)  # a sweep run: its own vehicle
    if scenario is not None:
        try:
            found = load_scenario(scenario)
        except ScenarioError as exc:  # said as the option it came from
            raise ScenarioError(list(exc.issues), source=f"--scenario {exc.source or scenario}") from None
    elif not result.scenario:
        raise ResultsError(f"{run_dir}/summary.json names no scenario; pass --scenario FILE (the scenario it flew)")
    else:
        first = found = None
        for base in (run_dir, Path.cwd(), _SCENARIOS):
            try:
                found = scenario_from_table(result.scenario, base_dir=base, source=f"{run_dir}/summary.json")
                break
            except (ScenarioError, ValueError) as exc:
                first = first or exc
        if found is None:
            raise ResultsError(
                f"{run_dir}/summary.json: cannot resolve the vehicle of its scenario ({first}); "
                "pass --scenario FILE (the scenario it flew)"
            )
    try:
        return apply_factors(found, factors).vehicle
    except (ParameterError, ValueError) as exc:
        raise ResultsError(
            f"{run_dir}/summary.json is damaged: its metrics.sweep_run.factors make no vehicle ({exc})"
        ) from None


def _factors(result: SimResult, run_dir: Path) -> dict[str, float]:
    """A sweep run's sampled factors (``metrics.sweep_run.factors``), checked: known names, each a
    finite number > 0."""
    from ..sim.batch import UNCERTAIN

    def damaged(why: str) -> ResultsError:
        return ResultsError(f"{run_dir}/summary.json is damaged: {why}")

    sweep_run = result.metrics.get("sweep_run", {})
    if not isinstance(sweep_run, dict):
        raise damaged(f"metrics.sweep_run must be a table, got {sweep_run!r}")
    factors = sweep_run.get("factors", {})
    if not isinstance(factors, dict):
        raise damaged(f"metrics.sweep_run.factors must be a table, got {factors!r}")
    for name, f in factors.items():
        if name not in UNCERTAIN:
            raise damaged(f"metrics.sweep_run.factors holds {name!r}, which is none of {sorted(UNCERTAIN)}")
        number = isinstance(f, (int, float)) and not isinstance(f, bool)
        if not (number and 0 < f < 1e300):  # finite as a float, an integer of 400 digits too
            shown = f"{f!r}" if len(repr(f)) < 30 else f"a value of {len(repr(f))} characters"
            raise damaged(f"metrics.sweep_run.factors.{name} must be a finite number > 0, got {shown}")
    return {name: float(f) for name, f in factors.items()}


def _check(name: str, value: float, low: float, high: float) -> float:
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and low < value <= high):
        raise ValueError(f"{name} = {value!r} must be a number in ({low:g}, {high:g}]")
    return float(value)


def _count(n: float) -> str:
    return f"{int(n)}" if n < 1e12 else f"{n:.3g}"


def frame_times(from_s: float, to_s: float, fps: float, speed: float) -> np.ndarray:
    """The flight time of every frame: ``from_s + k * speed / fps`` up to ``to_s`` (both ends).

    Parameters
    ----------
    from_s, to_s : float
        The window of flight time (s), ``from_s < to_s``.
    fps : float
        Frames per second of the replay.
    speed : float
        Flight seconds per replay second.

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``n <= MAX_FRAMES``.

    Raises
    ------
    ValueError
        When the window would take more than :data:`MAX_FRAMES` frames; the message gives the
        options, the frames asked for, the limit and how to ask for fewer. Said before any array
        of that size is made.
    """
    asked = (to_s - from_s) * fps / speed  # the frames after the first; float: never an array
    n = math.floor(asked + 1e-9) + 1 if math.isfinite(asked) else math.inf
    if n > MAX_FRAMES:
        longest = (MAX_FRAMES - 1) * speed / fps
        raise ValueError(
            f"--fps {fps:g} and --speed {speed:g} over {from_s:g} to {to_s:g} s of flight ask for {_count(n)} "
            f"frames; a replay has at most {MAX_FRAMES}: ask for fewer with a lower --fps, a higher --speed or "
            f"a shorter window --from-s/--to-s (at most {longest:.3g} s of flight at these --fps and --speed)"
        )
    return from_s + np.arange(n) * speed / fps


def _window(t: np.ndarray, from_s: float | None, to_s: float | None) -> tuple[float, float]:
    """The window ``[from, to]`` of the run's time ``t`` asked for, checked (the options named)."""
    t0, t1 = float(t[0]), float(t[-1])
    lo = t0 if from_s is None else float(from_s)
    hi = t1 if to_s is None else float(to_s)
    inside = math.isfinite(lo) and math.isfinite(hi) and t0 - 1e-9 <= lo < hi <= t1 + 1e-9
    if inside:
        return lo, hi
    span = "(the run's time, s)"
    if from_s is not None and to_s is None:
        raise ValueError(f"--from-s = {lo:g} must be in [{t0:g}, {t1:g}) {span}")
    if to_s is not None and from_s is None:
        raise ValueError(f"--to-s = {hi:g} must be in ({t0:g}, {t1:g}] {span}")
    raise ValueError(f"--from-s = {lo:g} and --to-s = {hi:g} must satisfy {t0:g} <= from < to <= {t1:g} {span}")


def _check_run_dir(run_dir: Path) -> None:
    """What :meth:`SimResult.load` does not say: a path that cannot be one, a sweep's directory."""
    text = str(run_dir)
    if "\x00" in text:
        raise ResultsError(f"cannot read {text!r}: it holds a NUL character, which no path may")
    try:
        is_sweep = (run_dir / "sweep.json").is_file() and not (run_dir / "timeseries.parquet").exists()
    except OSError:  # said by the loader, which names the reason
        return
    if is_sweep:
        raise ResultsError(
            f"{text} is a sweep's directory, not a run's: fly one of its runs again with "
            f"tricopter sweep-run {text} --controller KIND --run I --out RUN_DIR, then replay RUN_DIR"
        )


def load_flight(
    run_dir: str | Path,
    *,
    fps: float = 25.0,
    speed: float = 1.0,
    from_s: float | None = None,
    to_s: float | None = None,
    scenario: str | Path | None = None,
) -> Flight:
    """The frames of the run in ``run_dir`` (see the module docstring).

    Parameters
    ----------
    run_dir : str or Path
    fps : float
        Frames per second of the replay (0, 120].
    speed : float
        Flight seconds per replay second (0, 100]: 1 real time, 0.25 four times slower.
    from_s, to_s : float, optional
        The window of flight time (default: all of it).
    scenario : str or Path, optional
        The scenario file the run flew, when its summary's scenario cannot be resolved.

    Raises
    ------
    ResultsError
        A directory that is no run (a sweep's directory is told to go through
        ``tricopter sweep-run``), damaged files, or a vehicle that cannot be resolved.
    ScenarioError
        ``scenario`` cannot be read or is invalid (named as ``--scenario``).
    ValueError
        Options out of range (the message names the option, its value and the range), a window
        outside the run, or more frames than :data:`MAX_FRAMES` (:func:`frame_times`).
    """
    run_dir = Path(run_dir)
    fps = _check("--fps", fps, 0.0, 120.0)
    speed = _check("--speed", speed, 0.0, 100.0)
    _check_run_dir(run_dir)
    result = SimResult.load(run_dir)
    t = result.t_s
    if t.size == 0:
        raise ResultsError(f"{run_dir}/timeseries.parquet has no samples to replay")
    lo, hi = _window(t, from_s, to_s)
    frame_t = frame_times(lo, hi, fps, speed)
    vehicle = resolve_vehicle(result, run_dir, scenario)
    idx = np.clip(np.searchsorted(t, frame_t + 1e-9, side="right") - 1, 0, t.size - 1)
    x = result.state[idx]
    window = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    names = {n: i for i, n in enumerate(result.extra_names)}
    ref = None
    if all(f"traj_p_W_{a}_m" in names for a in "xyz"):
        ref = result.extra[window][:, [names[f"traj_p_W_{a}_m"] for a in "xyz"]]
    euler = result.euler_rad[idx]
    omega = x[:, OMEGA]
    tilt = x[:, TILT][:, 0]
    ext = result.external[idx]
    series = {
        "roll_rad": euler[:, 0],
        "pitch_rad": euler[:, 1],
        "yaw_rad": euler[:, 2],
        "altitude_m": x[:, P_W][:, 2],
        "tilt_rad": tilt,
        **{f"omega{i + 1}_radps": omega[:, i] for i in range(3)},
    }
    ref_now = result.reference[idx]  # REF layout: roll, pitch, yaw, altitude set points first
    series["error_roll_rad"] = ref_now[:, 0] - euler[:, 0]
    series["error_pitch_rad"] = ref_now[:, 1] - euler[:, 1]
    series["error_yaw_rad"] = wrap_angle(ref_now[:, 2] - euler[:, 2])
    series["error_altitude_m"] = ref_now[:, 3] - x[:, P_W][:, 2]
    if ref is not None:
        traj_now = result.extra[idx][:, [names[f"traj_p_W_{a}_m"] for a in "xyz"]]
        series["error_position_m"] = np.linalg.norm(traj_now - x[:, P_W], axis=1)
    return Flight(
        t_s=t[idx],
        p_W_m=x[:, P_W],
        v_W_mps=x[:, V_W],
        q_WB=x[:, Q_WB],
        euler_rad=euler,
        tilt_rad=tilt,
        omega_radps=omega,
        thrust_N=vehicle.rotor.thrust_coeff_Ns2prad2 * omega**2,
        wind_W_mps=ext[:, EXT_WIND_W],
        torque_B_Nm=ext[:, EXT_TORQUE_B],
        path_t_s=t[window],
        path_W_m=result.state[window][:, P_W],
        reference_W_m=ref,
        series=series,
        vehicle=vehicle,
        fps=fps,
        speed=speed,
        source=str(run_dir),
        termination=result.termination,
    )
