"""Controller kinds a scenario can name in ``[controller] kind = ...``.

Each kind reads its own configuration (gains) from the scenario's ``[controller]`` table and is
built from the controller's NOMINAL vehicle model only: the true vehicle never reaches it.
"""

from __future__ import annotations

from .._schema import TableReader
from .adaptive_st import ADAPTIVE_ST_KIND
from .cascaded_pid import CascadedPID, CascadedPIDGains
from .hinf import HINF_KIND
from .kinds import ControllerKind, Tunable, read_gains
from .lqg import LQG_KIND
from .pid import PID_KIND

__all__ = ["CONTROLLER_KINDS", "ControllerKind", "read_gains", "register"]

CONTROLLER_KINDS: dict[str, ControllerKind] = {}


def register(kind: ControllerKind) -> None:
    """Add a controller kind (a user's own controller, or the shipped ones below)."""
    CONTROLLER_KINDS[kind.name] = kind


def _read_cascaded(reader: TableReader) -> CascadedPIDGains | None:
    return read_gains(reader.table("gains"), CascadedPIDGains)


_CASCADED_TUNABLES = (
    Tunable("roll_pitch_attitude_kp", ("gains", "attitude_kp_per_s"), (0, 1), 0.4, 2.5),
    Tunable("roll_pitch_rate_kp", ("gains", "rate_kp_per_s"), (0, 1), 0.4, 2.0),
    Tunable("roll_pitch_rate_ki", ("gains", "rate_ki_per_s2"), (0, 1), 0.2, 4.0),
    Tunable("yaw_attitude_kp", ("gains", "attitude_kp_per_s"), (2,), 0.4, 2.5),
    Tunable("yaw_rate_kp", ("gains", "rate_kp_per_s"), (2,), 0.4, 2.5),
    Tunable("altitude_kp", ("gains", "altitude_kp_per_s2"), (), 0.4, 3.0),
    Tunable("altitude_kd", ("gains", "altitude_kd_per_s"), (), 0.4, 2.5),
)

# the cascaded PID's roll loop (-3 dB at 13.8 rad/s) lags 18 deg at 2 rad/s and 41 deg at 5: a
# position loop of 0.5 Hz (crossover 5.9 rad/s) keeps about 25 deg of phase margin; 0.8 Hz keeps 5
# deg, tracks a little better but falls into a limit cycle after a yaw turn or a far start
register(
    ControllerKind(
        name="cascaded_pid",
        read=_read_cascaded,
        build=lambda gains, model, rate_hz: CascadedPID(model, gains, rate_hz),
        position_bandwidth_hz=0.5,
        tunables={"paper": _CASCADED_TUNABLES, "free_flight": _CASCADED_TUNABLES},
    )
)
register(ADAPTIVE_ST_KIND)
register(PID_KIND)
register(LQG_KIND)
register(HINF_KIND)
