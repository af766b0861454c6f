"""From a flight log to a model of the vehicle: output-error identification on the truth plant.

``tricopter identify LOG --out DIR`` (docs/identify.md): :func:`read_log` reads an ArduPilot
DataFlash log or a run directory as a :class:`FlightLog`; :func:`identify` fits the vehicle's
unknowns with their intervals; :mod:`tricopter.identify.report` writes ``vehicle.toml``, the report
and the figures.
"""

from __future__ import annotations

from pathlib import Path

from ..params import VehicleParams
from .dataflash import is_dataflash, read_dataflash
from .errors import LogError
from .fit import Estimate, Identification, identify
from .flight_log import FlightLog, flight_log_from_run

__all__ = ["Estimate", "FlightLog", "Identification", "LogError", "flight_log_from_run", "identify", "read_log"]


def read_log(path: str | Path, vehicle: VehicleParams | None = None, imu: str = "auto") -> FlightLog:
    """A DataFlash log (``vehicle`` needed: its rotor speed limit scales the motors' commands;
    ``imu`` says which of its messages holds the IMU: :data:`~tricopter.identify.dataflash.IMU_SOURCES`)
    or a run directory.

    Raises
    ------
    LogError
        Neither, or one that cannot be used (the message says what is missing).
    """
    p = Path(path)
    if p.is_dir():
        if imu != "auto":
            raise LogError(str(p), f"is a run directory, which has one IMU: imu={imu!r} is for DataFlash logs")
        return flight_log_from_run(p)
    if not p.exists():
        raise LogError(str(p), "does not exist (give a DataFlash .BIN log or a run directory)")
    if not is_dataflash(p):
        raise LogError(
            str(p), "is neither a run directory nor a DataFlash log (a .BIN file starts with the bytes A3 95)"
        )
    if vehicle is None:
        raise LogError(
            str(p), "is a DataFlash log, which does not say which vehicle flew: name the start vehicle (--vehicle)"
        )
    return read_dataflash(p, vehicle, imu)
