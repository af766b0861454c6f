"""A flight log as identification reads it: measured outputs and the commands that caused them.

Whatever the source (an ArduPilot DataFlash log, :mod:`tricopter.identify.dataflash`, or a run
directory of this project, :func:`flight_log_from_run`), identification sees the same record: on
one time grid, the gyro and accelerometer (body FLU, SI), the attitude and velocity estimates
(ENU) that restart the model at each segment, and the plant's command
``[omega1, omega2, omega3, tilt]`` held from each sample to the next. Nothing here is the truth: a
run directory's true state is never read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ResultsError, TricopterError
from ..estimation.eskf import ESKF_LOG_NAMES
from ..rotation import quat_from_euler
from ..sensors.flight import FLIGHT_LOG_NAMES
from ..sim.results import SimResult
from ..sim.scenario import scenario_from_table
from ..state import INPUT_SIZE
from .errors import LogError

__all__ = ["FlightLog", "flight_log_from_run"]


@dataclass(frozen=True)
class FlightLog:
    """Measured outputs and commands on one time grid (n samples).

    Attributes
    ----------
    source : str
        The file or directory read.
    t_s : numpy.ndarray, shape (n,)
        Increasing sample times.
    gyro_B_radps, accel_B_mps2 : numpy.ndarray, shape (n, 3)
        The IMU's body rates and specific force (FLU), as logged (filtered, biased, noisy).
    q_WB : numpy.ndarray, shape (n, 4)
        Attitude estimate (FLU body in ENU).
    v_W_mps : numpy.ndarray, shape (n, 3)
        Velocity estimate (ENU).
    command : numpy.ndarray, shape (n, INPUT_SIZE)
        The plant's command held from ``t_s[k]`` to ``t_s[k + 1]``.
    airborne : numpy.ndarray of bool, shape (n,)
        Samples in flight (usable for the fit).
    plant_step_s : float
        The longest step the replay takes (the run's own plant step; a DataFlash log's sample period,
        at most 2.5 ms).
    imu_window_s : float
        Each IMU sample is the mean over this window before it (an IMU's period; 0: the value at
        the sample).
    imu_delta_angles : bool
        The gyro's samples are delta angles over the interval since the sample before, divided by
        it (the rate's continuous mean, as ArduPilot's ``SIDD`` and an integrating IMU report;
        ``imu_window_s`` is then that interval's usual length), not the mean of the plant steps'
        end rates (this project's flight sensors).
    gyro_filter_hz, accel_filter_hz : float
        Cut-off of the low-pass (second-order Butterworth) the logged IMU went through, 0 for none.
    vehicle_preset : str or None
        The preset the log says the vehicle is (a run's scenario), if any.
    params : dict
        The autopilot's parameters from the log (empty for a run).
    excitation : tuple of str
        What the log says excited the vehicle (``"SystemID roll 0.5-10 Hz, 20 s"``...).
    model_error_rel : dict
        Per unknown (:data:`~tricopter.identify.fit.UNKNOWNS`' names), the relative standard
        deviation of the error reading this kind of log leaves in its estimate however long the
        log is (added to the statistical one; empty: none known).
    """

    source: str
    t_s: np.ndarray
    gyro_B_radps: np.ndarray
    accel_B_mps2: np.ndarray
    q_WB: np.ndarray
    v_W_mps: np.ndarray
    command: np.ndarray
    airborne: np.ndarray
    plant_step_s: float = 1e-3
    imu_window_s: float = 0.0
    imu_delta_angles: bool = False
    gyro_filter_hz: float = 0.0
    accel_filter_hz: float = 0.0
    vehicle_preset: str | None = None
    params: dict[str, float] = field(default_factory=dict)
    excitation: tuple[str, ...] = ()
    model_error_rel: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.t_s.shape[0]
        shapes = {
            "gyro_B_radps": (n, 3),
            "accel_B_mps2": (n, 3),
            "q_WB": (n, 4),
            "v_W_mps": (n, 3),
            "command": (n, INPUT_SIZE),
            "airborne": (n,),
        }
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"FlightLog.{name} must have shape {shape}, got {getattr(self, name).shape}")
        if n < 2 or not np.all(np.diff(self.t_s) > 0.0):
            raise LogError(self.source, "its sample times are not increasing")
        for name in ("gyro_B_radps", "accel_B_mps2", "q_WB", "v_W_mps", "command"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise LogError(self.source, f"holds non-finite values in {name}")

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def airborne_s(self) -> float:
        """Time in the air (s), gaps in the log's samples (over ten sample periods) left out."""
        dt = np.diff(self.t_s)
        flown = self.airborne[:-1] & self.airborne[1:] & (dt <= 10.0 * np.median(dt))
        return float(np.sum(dt[flown]))


_RUN_COLUMNS = (
    *FLIGHT_LOG_NAMES[0:6],  # the IMU's gyro and accelerometer
    *ESKF_LOG_NAMES[6:9],  # the estimate's roll, pitch, yaw
    *ESKF_LOG_NAMES[3:6],  # and velocity
)
_LIFT_OFF_M = 0.05


def flight_log_from_run(directory: str | Path) -> FlightLog:
    """The log of a run directory (``tricopter run ... --out DIR``) flown with flight sensors
    (``[sensors] kind = "flight"``) and an estimator, on a free mount.

    The IMU's samples, the estimator's attitude and velocity, and the controller's command are
    read; the true state is not. The vehicle is airborne from the first sample on which the
    estimated height is more than 5 cm above the ground (the scenario's starting height when it
    starts in the air) until the end.

    Raises
    ------
    LogError
        Not a run directory, or one without the IMU or the estimate, or a test-bed run.
    """
    path = Path(directory)
    try:
        run = SimResult.load(path)
    except ResultsError as exc:
        raise LogError(
            str(path), "is not a run directory that can be read: " + "; ".join(map(str, exc.issues))
        ) from None
    if run.scenario.get("mount", "free") != "free":
        raise LogError(
            str(path), f"was flown on mount = {run.scenario.get('mount')!r}; identification needs free flight"
        )
    missing = [c for c in _RUN_COLUMNS if c not in run.extra_names]
    if missing:
        what = (
            "flight sensors ([sensors] kind = 'flight')"
            if missing[0].startswith("imu")
            else "an estimator ([estimator])"
        )
        raise LogError(
            str(path), f"lacks the columns {missing[:3]}{' ...' if len(missing) > 3 else ''}: fly it with {what}"
        )
    cols = {name: run.extra[:, run.extra_names.index(name)] for name in _RUN_COLUMNS}
    gyro = np.column_stack([cols[c] for c in _RUN_COLUMNS[0:3]])
    accel = np.column_stack([cols[c] for c in _RUN_COLUMNS[3:6]])
    q = quat_from_euler(np.column_stack([cols[c] for c in _RUN_COLUMNS[6:9]]))
    v = np.column_stack([cols[c] for c in _RUN_COLUMNS[9:12]])
    z = (
        run.extra[:, run.extra_names.index("est_p_W_z_m")]
        if "est_p_W_z_m" in run.extra_names
        else np.zeros(len(run.t_s))
    )
    airborne = np.maximum.accumulate(z > _LIFT_OFF_M)
    if not run.completed:  # the last samples of a crash are not flight
        airborne = airborne & (run.t_s < run.t_end_s - 0.5)
    try:
        scenario = scenario_from_table(run.scenario, base_dir=path, source=str(path))
        imu_window, plant_step = 1.0 / scenario.sensors.imu.rate_hz, scenario.sim.dt_s
    except (TricopterError, AttributeError):
        raise LogError(str(path), "holds a scenario that does not load any more: its IMU rate is unknown") from None
    vehicle = run.scenario.get("vehicle", {})
    preset = vehicle.get("preset") if isinstance(vehicle, dict) else None
    return FlightLog(
        source=str(path),
        t_s=run.t_s.copy(),
        gyro_B_radps=gyro,
        accel_B_mps2=accel,
        q_WB=q,
        v_W_mps=v,
        command=run.command.copy(),
        airborne=airborne,
        plant_step_s=plant_step,
        imu_window_s=imu_window,
        vehicle_preset=preset if isinstance(preset, str) else None,
        excitation=(f"run {run.scenario.get('description', '')!s}".strip(),),
    )
