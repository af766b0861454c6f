"""Reading a scenario's ``[sensors]`` and ``[estimator]`` tables.

``[sensors]`` holds the test bed's sensors or the flight sensors;

``kind = "testbed"`` (the default) takes the test bed's noise keys (:data:`TESTBED_KEYS`);
``kind = "flight"`` takes the sub-tables ``imu``, ``baro``, ``mag``, ``position`` and an optional
``rangefinder``, each key with a default (``docs/sensors.md``), so ``kind = "flight"`` alone is a
complete table. ``noiseless = true`` zeroes every noise, bias and drift of either kind.
``[estimator]`` chooses what the controller sees of the flight sensors (``docs/sensors.md``).
"""

from __future__ import annotations

import dataclasses
import math

from .._schema import TableReader
from ..estimation.complementary import ComplementaryConfig
from ..estimation.eskf import IMU_BUFFER_CAPACITY, MEAS_QUEUE_CAPACITY, imu_samples_per_filter_step, whole_fractions
from ..estimation.estimator import ESTIMATOR_KINDS, EstimatorConfig, default_filter_rate_hz, filter_model
from ..sensors.flight import (
    FIFO_CAPACITY,
    POSITION_SOURCES,
    AidingConfig,
    FlightSensorConfig,
    ImuConfig,
    PositionConfig,
    RangefinderConfig,
)
from ..sensors.suite import SensorConfig

__all__ = ["MAX_NOISE", "MAX_SENSOR_LATENCY_S", "TESTBED_KEYS", "read_estimator", "read_sensors"]

TESTBED_KEYS = {
    # scenario key: (SensorConfig field, factor to SI)
    "roll_pitch_white_deg": ("roll_pitch_white_rad", math.pi / 180.0),
    "roll_pitch_drift_deg": ("roll_pitch_drift_rad", math.pi / 180.0),
    "yaw_white_deg": ("yaw_white_rad", math.pi / 180.0),
    "yaw_drift_deg": ("yaw_drift_rad", math.pi / 180.0),
    "attitude_drift_tau_s": ("attitude_drift_tau_s", 1.0),
    "gyro_white_degps": ("gyro_white_radps", math.pi / 180.0),
    "gyro_drift_degps": ("gyro_drift_radps", math.pi / 180.0),
    "gyro_drift_tau_s": ("gyro_drift_tau_s", 1.0),
    "altitude_white_m": ("altitude_white_m", 1.0),
    "vertical_speed_white_mps": ("vertical_speed_white_mps", 1.0),
    "horizontal_position_white_m": ("horizontal_position_white_m", 1.0),
    "horizontal_velocity_white_mps": ("horizontal_velocity_white_mps", 1.0),
}
MAX_NOISE = 1e3
"""Largest noise, bias or drift level a flight sensor key may give (in its SI unit)."""
MAX_SENSOR_LATENCY_S = 1.0
"""Longest latency of an aiding sensor."""
_FLIGHT_TABLES = ("imu", "baro", "mag", "position", "rangefinder")


def read_sensors(
    r: TableReader, control_rate_hz: float | None, dt_s: float | None, duration_s: float | None
) -> SensorConfig | FlightSensorConfig | None:
    """The validated ``[sensors]`` table (``None``, with issues recorded, when invalid)."""
    kind = r.string("kind", "testbed", choices=("testbed", "flight"))
    noiseless = r.boolean("noiseless", False)
    if kind == "flight":
        for key in TESTBED_KEYS:
            if r.has(key):
                r.add_issue(key, "is a key of the test bed's sensors (kind = 'testbed'), not of kind = 'flight'")
                r.skip(key)
        config = _read_flight(r, control_rate_hz, dt_s, duration_s, bool(noiseless))
        r.finish()
        if config is None or noiseless is None:
            return None
        return config.scaled(0.0) if noiseless else config
    for key in _FLIGHT_TABLES:
        if r.has(key):
            if kind is not None:  # an unknown kind is reported already
                r.add_issue(key, "is a table of the flight sensors: give kind = 'flight' to use them")
            r.skip(key)
    config = _read_testbed(r, bool(noiseless)) if noiseless is not None else None
    r.finish()
    return config if kind is not None else None


def _read_testbed(r: TableReader, noiseless: bool) -> SensorConfig | None:
    defaults = SensorConfig()
    if noiseless:
        for key in [k for k in TESTBED_KEYS if r.has(k)]:
            r.add_issue(key, "cannot be given together with noiseless = true (which zeroes every noise)")
    values: dict[str, float] = {}
    ok = True
    for key, (name, factor) in TESTBED_KEYS.items():
        default = getattr(defaults, name) / factor
        v = r.number(key, default, gt=0.0) if key.endswith("tau_s") else r.number(key, default, ge=0.0)
        ok &= v is not None
        if v is not None:
            values[name] = v * factor
    if not ok:
        return None
    if noiseless:
        values.update({k: 0.0 for k in values if not k.endswith("tau_s")})
    return SensorConfig(**values)


def _rate(r: TableReader, default: float, dt_s: float | None, low: float = 0.1) -> float | None:
    """A sample rate in ``[low, 1/dt_s]``: a sensor samples at most once per plant step (so a
    default faster than the plant becomes the plant's rate)."""
    high = 1.0 / dt_s if dt_s else 1e6
    return r.number("rate_hz", min(default, high), ge=low, le=high)


def _latency(r: TableReader, default: float, rate: float | None) -> float | None:
    latency = r.number("latency_s", default, ge=0.0, le=MAX_SENSOR_LATENCY_S)
    if latency is not None and rate is not None and latency * rate > FIFO_CAPACITY - 2:
        r.add_issue(
            "latency_s",
            f"must be <= {FIFO_CAPACITY - 2} sample periods = {(FIFO_CAPACITY - 2) / rate:g} s at rate_hz = "
            f"{rate:g} (samples in flight are held in a ring of {FIFO_CAPACITY}), got {latency:g}",
        )
        return None
    return latency


def _arrives(r: TableReader, rate: float | None, latency: float | None, duration_s: float | None) -> bool:
    """Whether a sample taken in the run (the first at ``1 / rate_hz``) becomes available before its
    end; an issue otherwise (the sensor would give nothing but the sample taken before the start).
    Only a rate or latency the file gives is checked: the defaults of a sensor the file does not set
    up may well not act in a very short run (of the IMU alone, say)."""
    if None in (rate, latency, duration_s) or not (r.has("rate_hz") or r.has("latency_s")):
        return True
    if 1.0 / rate + latency >= duration_s and latency < duration_s and r.has("latency_s") and not r.has("rate_hz"):
        r.add_issue(
            "latency_s",
            f"must be < duration_s - 1/rate_hz = {duration_s - 1.0 / rate:.4g} (the first sample of the run, taken at "
            f"1/rate_hz = {1.0 / rate:g} s, would arrive after its end), got {latency:g}",
        )
        return False
    if latency >= duration_s:
        r.add_issue(
            "latency_s",
            f"must be < duration_s = {duration_s:g} (no sample taken in the run would arrive before its end), "
            f"got {latency:g}",
        )
        return False
    if 1.0 / rate + latency >= duration_s:
        r.add_issue(
            "rate_hz",
            f"must be > 1/(duration_s - latency_s) = {1.0 / (duration_s - latency):.4g} Hz (slower, no sample taken "
            f"in the run arrives before its end at duration_s = {duration_s:g}), got {rate:g}",
        )
        return False
    return True


def _level(r: TableReader, key: str, default: float, noiseless: bool) -> float | None:
    if noiseless and r.has(key):
        r.add_issue(key, "cannot be given together with noiseless = true (which zeroes every noise)")
    return r.number(key, default, ge=0.0, le=MAX_NOISE)


def _levels(r: TableReader, key: str, default, noiseless: bool):
    if noiseless and r.has(key):
        r.add_issue(key, "cannot be given together with noiseless = true (which zeroes every noise)")
    return r.vector(key, 3, tuple(default), ge=0.0, le=MAX_NOISE)


def _window(r: TableReader, key: str, duration_s: float | None, rate: float | None):
    w = r.vector(key, 2, None, ge=0.0)
    if w is not None and not w[1] > w[0]:
        r.add_issue(key, f"must be [start_s, end_s] with end_s > start_s, got {list(w)}")
        return None
    if w is not None and duration_s is not None and w[0] >= duration_s:
        r.add_issue(key, f"must start before the end of the run (duration_s = {duration_s:g}), got {list(w)}")
        return None
    if w is not None and rate is not None and w[1] - w[0] < 1.0 / rate * (1.0 - 1e-9):
        r.add_issue(
            key,
            f"must last at least one sample period 1/rate_hz = {1.0 / rate:g} s (a shorter window may hold no "
            f"sample), got {list(w)}",
        )
        return None
    return w


def _faults_act(p: TableReader, position: dict, duration_s: float | None) -> bool:
    """Whether the glitch can act (issues otherwise); a warning for an outage over the whole run."""
    outage, glitch, offset, rate = position["outage_s"], position["glitch_s"], position["glitch_m"], position["rate_hz"]
    ok = True
    if glitch is not None and offset is not None and not any(offset):
        p.add_issue("glitch_m", "is zero: the glitch would never act")
        ok = False
    if glitch is not None and outage is not None and outage[0] <= glitch[0] and glitch[1] <= outage[1]:
        p.add_issue(
            "glitch_s",
            f"lies within outage_s = {list(outage)} (no samples are taken there): the glitch would never act, "
            f"got {list(glitch)}",
        )
        ok = False
    if outage is not None and rate is not None and duration_s is not None:
        if outage[0] < 1.0 / rate and outage[1] >= duration_s:
            p.warn(
                "outage_s",
                f"= [{outage[0]:g}, {outage[1]:g}] covers the whole run: the position source gives no sample after the "
                "one taken before the start (an estimator dead-reckons from it)",
            )
    return ok


def _read_flight(
    r: TableReader, control_rate_hz: float | None, dt_s: float | None, duration_s: float | None, noiseless: bool
) -> FlightSensorConfig | None:
    ok = True
    # IMU
    t = r.table("imu")
    d = ImuConfig()
    imu_rate = _rate(t, max(d.rate_hz, control_rate_hz or 0.0), dt_s)
    if imu_rate is not None and control_rate_hz is not None and imu_rate < control_rate_hz * (1 - 1e-9):
        t.add_issue(
            "rate_hz",
            f"must be >= control_rate_hz = {control_rate_hz:g} (a sample per control period at least), "
            f"got {imu_rate:g}",
        )
        imu_rate = None
    imu_values = {"rate_hz": imu_rate}
    for key in (
        "gyro_noise_density_radps_rthz",
        "accel_noise_density_mps2_rthz",
        "gyro_bias_initial_radps",
        "accel_bias_initial_mps2",
        "gyro_bias_walk_radps_rts",
        "accel_bias_walk_mps2_rts",
    ):
        imu_values[key] = _level(t, key, getattr(d, key), noiseless)
    imu_values["bias_model"] = t.string("bias_model", d.bias_model, choices=("random_walk", "gauss_markov"))
    imu_values["bias_tau_s"] = t.number("bias_tau_s", d.bias_tau_s, ge=1e-3, le=1e7)
    if imu_values["bias_model"] == "random_walk" and t.has("bias_tau_s"):
        t.add_issue("bias_tau_s", "is used only with bias_model = 'gauss_markov'")
        ok = False
    for key in ("gyro_bias_walk_radps_rts", "accel_bias_walk_mps2_rts"):
        if imu_values["bias_model"] == "gauss_markov" and t.has(key):
            t.add_issue(key, "is used only with bias_model = 'random_walk' (a Gauss-Markov bias moves by bias_tau_s)")
            ok = False
    t.finish()
    ok &= None not in imu_values.values()
    # barometer and magnetometer
    b = r.table("baro")
    db = FlightSensorConfig().baro
    baro_rate = _rate(b, db.rate_hz, dt_s)
    baro = dict(
        rate_hz=baro_rate,
        latency_s=_latency(b, db.latency_s, baro_rate),
        noise=_level(b, "noise_m", db.noise, noiseless),
        drift_walk_rts=_level(b, "drift_walk_m_rts", db.drift_walk_rts, noiseless),
        drift_initial=_level(b, "drift_initial_m", db.drift_initial, noiseless),
    )
    ok &= _arrives(b, baro_rate, baro["latency_s"], duration_s)
    b.finish()
    m = r.table("mag")
    dm = FlightSensorConfig().mag
    mag_rate = _rate(m, dm.rate_hz, dt_s)
    mag = dict(
        rate_hz=mag_rate,
        latency_s=_latency(m, dm.latency_s, mag_rate),
        noise=_level(m, "noise_rad", dm.noise, noiseless),
        hard_iron_rad=m.number("hard_iron_rad", 0.0, ge=-math.pi, le=math.pi),
    )
    ok &= _arrives(m, mag_rate, mag["latency_s"], duration_s)
    m.finish()
    ok &= None not in baro.values() and None not in mag.values()
    # position source
    p = r.table("position")
    source = p.string("source", "mocap", choices=tuple(POSITION_SOURCES))
    dp = dataclasses.replace(PositionConfig(), **POSITION_SOURCES.get(source or "mocap", {}), source=source or "mocap")
    pos_rate = _rate(p, dp.rate_hz, dt_s)
    position = dict(
        source=source,
        rate_hz=pos_rate,
        latency_s=_latency(p, dp.latency_s, pos_rate),
        noise_m=_levels(p, "noise_m", dp.noise_m, noiseless),
        bias_initial_m=_levels(p, "bias_initial_m", dp.bias_initial_m, noiseless),
        bias_walk_m_rts=_levels(p, "bias_walk_m_rts", dp.bias_walk_m_rts, noiseless),
        velocity=dp.velocity,
    )
    if dp.velocity:
        position["velocity_noise_mps"] = _levels(p, "velocity_noise_mps", dp.velocity_noise_mps, noiseless)
    elif p.has("velocity_noise_mps"):
        p.add_issue(
            "velocity_noise_mps",
            f"is not measured by source = {source!r} (only 'gnss' and 'rtk' measure velocity)",
        )
        p.skip("velocity_noise_mps")
        ok = False
    ok &= _arrives(p, pos_rate, position["latency_s"], duration_s)
    position["outage_s"] = _window(p, "outage_s", duration_s, pos_rate)
    position["glitch_s"] = _window(p, "glitch_s", duration_s, pos_rate)
    position["glitch_m"] = p.vector("glitch_m", 3, (0.0, 0.0, 0.0), ge=-1e4, le=1e4)
    if p.has("glitch_m") != p.has("glitch_s"):
        p.add_issue("glitch_m" if p.has("glitch_m") else "glitch_s", "glitch_s and glitch_m go together")
        ok = False
    else:
        ok &= _faults_act(p, position, duration_s)
    p.finish()
    ok &= all(v is not None for k, v in position.items() if k not in ("outage_s", "glitch_s"))
    ok &= not (p.has("outage_s") and position["outage_s"] is None) and not (
        p.has("glitch_s") and position["glitch_s"] is None
    )
    # rangefinder (absent unless its table is given)
    rangefinder = None
    present = r.has("rangefinder")
    f = r.table("rangefinder")  # read even when absent: its name is then among the known keys
    if present:
        dr = RangefinderConfig()
        range_rate = _rate(f, dr.rate_hz, dt_s)
        values = dict(
            rate_hz=range_rate,
            latency_s=_latency(f, dr.latency_s, range_rate),
            noise_m=_level(f, "noise_m", dr.noise_m, noiseless),
            min_m=f.number("min_m", dr.min_m, gt=0.0, le=1e3),
            max_m=f.number("max_m", dr.max_m, gt=0.0, le=1e4),
        )
        if values["min_m"] is not None and values["max_m"] is not None and not values["max_m"] > values["min_m"]:
            f.add_issue("max_m", f"must be > min_m = {values['min_m']:g}, got {values['max_m']:g}")
            ok = False
        ok &= _arrives(f, range_rate, values["latency_s"], duration_s)
        f.finish()
        ok &= None not in values.values()
        if ok:
            rangefinder = RangefinderConfig(**values)
    if not ok:
        return None
    return FlightSensorConfig(
        imu=ImuConfig(**imu_values),
        baro=AidingConfig(**baro),
        mag=AidingConfig(**mag),
        position=PositionConfig(**position),
        rangefinder=rangefinder,
    )


_COMMON_ESTIMATOR_KEYS = (
    "initial_position_error_m",
    "initial_velocity_error_mps",
    "initial_attitude_error_deg",
    "initial_position_std_m",
    "initial_velocity_std_mps",
    "initial_attitude_std_deg",
    "draw_initial_error",
    "fuse_baro",
)
_ESTIMATOR_KEYS = {
    "none": (),
    "eskf": (
        *_COMMON_ESTIMATOR_KEYS,
        "gate_sigma",
        "align_s",
        "filter_rate_hz",
        "position_std_m",
        "velocity_std_mps",
        "baro_std_m",
        "heading_std_rad",
    ),
    "complementary": (
        *_COMMON_ESTIMATOR_KEYS,
        "k_p",
        "k_i",
        "k_heading",
        "k_vel",
        "accel_trust",
        "position_bandwidth_hz",
        "baro_bandwidth_hz",
    ),
}
"""The keys of each estimator kind beside ``kind``."""


def _keys_of_the_kind(r: TableReader, kind: str) -> None:
    """An issue for every key of another kind than ``kind``, naming the kinds it belongs to."""
    for key in r.keys():
        owners = [k for k, keys in _ESTIMATOR_KEYS.items() if key in keys]
        if owners and kind not in owners:
            owner = " or ".join(map(repr, owners))
            r.add_issue(key, f"is not a known key of kind = {kind!r}: it is a key of kind = {owner}")
            r.skip(key)


def _filter_rate(r: TableReader, imu_rate_hz: float | None) -> float | None:
    """``filter_rate_hz``: the IMU rate divided by a whole number (the default near 100 Hz)."""
    if imu_rate_hz is None:  # no flight sensors: refused with the kind
        r.skip("filter_rate_hz")
        return None
    rate = r.number("filter_rate_hz", default_filter_rate_hz(imu_rate_hz), gt=0.0, le=imu_rate_hz)
    if rate is None:
        return None
    if imu_samples_per_filter_step(imu_rate_hz, rate) is None:
        r.add_issue(
            "filter_rate_hz",
            f"must be sensors.imu.rate_hz = {imu_rate_hz:g} divided by a whole number ({whole_fractions(imu_rate_hz)}, "
            f"...): the filter steps once per whole number of IMU samples, got {rate:g}",
        )
        return None
    return rate


def read_estimator(r: TableReader, sensors, duration_s: float | None = None) -> EstimatorConfig | None:
    """The validated ``[estimator]`` table for the scenario's ``sensors`` (``None`` when invalid or
    when the sensors were); ``duration_s`` is the run's (for what would outlast it)."""
    kind = r.string("kind", "none", choices=tuple(ESTIMATOR_KINDS))
    flight = isinstance(sensors, FlightSensorConfig)
    if kind is not None:
        _keys_of_the_kind(r, kind)
    if kind not in (None, "none") and sensors is not None and not flight:
        r.add_issue("kind", f"{kind!r} needs the flight sensors ([sensors] kind = 'flight'); the test bed's "
                    "sensors measure the state directly")  # fmt: skip
        for key in _ESTIMATOR_KEYS[kind]:  # the kind's own keys: no second message for each
            r.skip(key)
        kind = None
    values: dict = {}
    if kind not in (None, "none"):
        for key in ("initial_position_error_m", "initial_velocity_error_mps"):
            values[key] = r.vector(key, 3, (0.0, 0.0, 0.0), ge=-1e4, le=1e4)
        values["initial_attitude_error_deg"] = r.vector(
            "initial_attitude_error_deg", 3, (0.0, 0.0, 0.0), ge=-180.0, le=180.0
        )
        values["initial_position_std_m"] = r.vector("initial_position_std_m", 3, None, ge=0.0, le=1e4)
        values["initial_velocity_std_mps"] = r.vector("initial_velocity_std_mps", 3, (0.1, 0.1, 0.1), ge=0.0, le=1e3)
        values["initial_attitude_std_deg"] = r.vector("initial_attitude_std_deg", 3, (2.0, 2.0, 5.0), ge=0.0, le=90.0)
        values["draw_initial_error"] = r.boolean("draw_initial_error", True)
        values["fuse_baro"] = r.boolean("fuse_baro", True)
    if kind == "eskf":
        values["gate_sigma"] = r.number("gate_sigma", 5.0, ge=1.0, le=1e6)
        values["align_s"] = r.number("align_s", 0.0, ge=0.0, le=1e4)
        values["filter_rate_hz"] = _filter_rate(r, sensors.imu.rate_hz if flight else None)
        for key in ("position_std_m", "velocity_std_mps"):
            values[key] = r.vector(key, 3, None, gt=0.0, le=1e4)
        values["baro_std_m"] = r.number("baro_std_m", None, gt=0.0, le=1e4)
        values["heading_std_rad"] = r.number("heading_std_rad", None, gt=0.0, le=math.pi)
        if values["fuse_baro"] is False and r.has("baro_std_m"):
            r.add_issue("baro_std_m", "is used only with fuse_baro = true")
            kind = None
        align = values["align_s"]
        if align is not None and duration_s is not None and align >= duration_s:
            r.warn(
                "align_s",
                f"= {align:g} is not shorter than the run (duration_s = {duration_s:g}): the ESKF never gates a "
                "measurement nor estimates the biases",
            )
        if flight and sensors.position.velocity is False and r.has("velocity_std_mps"):
            r.add_issue("velocity_std_mps", f"the position source {sensors.position.source!r} measures no velocity")
            values["velocity_std_mps"] = None
        if flight:
            latencies = {"position": sensors.position.latency_s, "mag": sensors.mag.latency_s}
            if values["fuse_baro"]:
                latencies["baro"] = sensors.baro.latency_s
            slowest = max(latencies, key=latencies.get)
            delay = latencies[slowest]
            rates = {"position": sensors.position.rate_hz, "mag": sensors.mag.rate_hz}
            if values["fuse_baro"]:
                rates["baro"] = sensors.baro.rate_hz
            wait = delay + (1.0 / values["filter_rate_hz"] if values["filter_rate_hz"] else 0.0)
            for name, rate in rates.items():
                if rate * wait > MEAS_QUEUE_CAPACITY - 2:
                    r.add_issue(
                        "kind",
                        f"sensors.{name}.rate_hz = {rate:g} Hz holds {rate * wait:.0f} samples in the ESKF's "
                        f"{delay:g} s horizon (sensors.{slowest}.latency_s) and its filter period, more than its "
                        f"queue of {MEAS_QUEUE_CAPACITY - 2}: lower the rate or the latency",
                    )
                    kind = None
            f_rate = values["filter_rate_hz"]
            limit = math.inf if f_rate is None else (IMU_BUFFER_CAPACITY - 1) / f_rate
            if latencies[slowest] > limit + 1e-12:
                r.add_issue(
                    "kind",
                    f"the ESKF fuses on a horizon delayed by the largest latency, here sensors.{slowest}.latency_s = "
                    f"{latencies[slowest]:g} s, which must be <= {IMU_BUFFER_CAPACITY - 1} filter periods = "
                    f"{limit:g} s at filter_rate_hz = {f_rate:g}",
                )
                kind = None
    if kind == "complementary":
        d = ComplementaryConfig()
        gains = {}
        for key in ("k_p", "k_i", "k_heading", "k_vel"):
            gains[key] = r.number(key, getattr(d, key), ge=0.0, le=1e3)
        gains["accel_trust"] = r.number("accel_trust", d.accel_trust, ge=0.0, le=1.0)
        gains["position_bandwidth_hz"] = r.number("position_bandwidth_hz", None, gt=0.0, le=1e3)
        gains["baro_bandwidth_hz"] = r.number("baro_bandwidth_hz", d.baro_bandwidth_hz, gt=0.0, le=1e3)
        if values["fuse_baro"] is False and r.has("baro_bandwidth_hz"):
            r.add_issue("baro_bandwidth_hz", "is used only with fuse_baro = true")
            gains["baro_bandwidth_hz"] = math.nan
        if flight and not sensors.position.velocity and r.has("k_vel"):
            r.add_issue(
                "k_vel",
                "is used only with a position source that measures velocity ('gnss', 'rtk'), not source = "
                f"{sensors.position.source!r}",
            )
            gains["k_vel"] = math.nan
        if flight:  # the discrete loops stay stable (and close to their continuous design) for w_n T <= 0.5
            for key, source, rate in (
                ("position_bandwidth_hz", "sensors.position.rate_hz", sensors.position.rate_hz),
                ("baro_bandwidth_hz", "sensors.baro.rate_hz", sensors.baro.rate_hz),
            ):
                limit = rate / (4.0 * math.pi)
                if gains[key] is not None and gains[key] > limit * (1 + 1e-12):
                    r.add_issue(
                        key,
                        f"must be <= {source} / (4 pi) = {limit:.4g} Hz (the filter corrects once per sample: "
                        f"faster than that its loop rings or diverges), got {gains[key]:g}",
                    )
                    gains[key] = math.nan
        bad = any(
            v is None or (isinstance(v, float) and math.isnan(v))
            for k, v in gains.items()
            if k != "position_bandwidth_hz"
        )
        bad |= gains["position_bandwidth_hz"] is not None and math.isnan(gains["position_bandwidth_hz"])
        bad |= r.has("position_bandwidth_hz") and gains["position_bandwidth_hz"] is None
        values["complementary"] = None if bad else ComplementaryConfig(**gains)
    r.finish()
    if kind is None or sensors is None:
        return None
    optional = ("initial_position_std_m", "position_std_m", "velocity_std_mps", "baro_std_m", "heading_std_rad")
    if any(v is None for k, v in values.items() if k not in optional):
        return None
    if kind == "none":
        return EstimatorConfig()
    model = filter_model(sensors)
    for key in ("position_std_m", "velocity_std_mps", "baro_std_m", "heading_std_rad"):
        if values.get(key) is not None:
            model[key] = values[key]
    return EstimatorConfig(kind=kind, model=model, **values)
