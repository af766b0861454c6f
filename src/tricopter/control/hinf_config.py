"""Configuration of the H∞ baseline (``kind = "hinf"``): the per-channel weights, their defaults,
and the reader of the scenario's ``[controller.hinf]`` table.

The design that uses them is :mod:`tricopter.control.hinf_design`; the controller that runs the
design is :mod:`tricopter.control.hinf`.

Weights (:class:`HinfWeights`, in acceleration units so one set suits vehicles of any size; the
design multiplies them by ``J_i``):

* ``W1(s) = w1 (s/M + w_b) / (s + A w_b)``: near-integral action (gain ``w1/A`` at DC, pole at
  ``A w_b``), sensitivity bandwidth ``w_b`` and high-frequency sensitivity bound ``M`` (spec §7:
  ``M = 2``, ``A = 1e-3``);
* ``W2(s) = (w2 / J_i) (w_hi / w_lo) (s + w_lo) / (s + w_hi)`` on the command: a proper
  high-pass (gain ``w2`` per unit of commanded acceleration below ``w_lo``, ``w2 w_hi / w_lo``
  above ``w_hi``). Its direct term makes ``D12`` full rank. Because the disturbance enters at the
  plant input, ``W2`` bounds the input complementary sensitivity (``W2 T_i J_i W_d``): the
  corner ``w_lo`` is the main knob of the crossover (raising it raises the crossover), and the
  rise above it is the roll-off of the loop and its robustness to unmodelled actuator dynamics;
* ``W_d``: input disturbance (rad/s² or m/s²; ``J_i W_d`` in N m or N). The ``W1 G S_i W_d``
  block keeps the design from cancelling the (shifted) plant integrators, which would make the
  rejection of a constant disturbance as slow as ``eps``;
* ``W_np``, ``W_nr``: measurement noise (rad and rad/s, m and m/s), by default the test bed's
  sensor noise; they make ``D21`` full row rank and set how the angle and the rate measurement
  are blended (a complementary filter near ``W_nr / W_np``).

The defaults (:class:`HinfConfig`) follow one rule for every channel: ``w_b`` = 3 x the target
crossover, ``w_hi`` = 20 x target, ``w1 = w2 = W_d = 1``, sensor-level noise weights, and ``w_lo``
tuned to put the crossover at spec §7's 9.0, 7.6, 7.7 and 3.0 rad/s on jin2017 (phase margins
59-63°). The controllers are error-feedback (one degree of freedom) with integral action, so a
reference step, or an initial offset, overshoots by about a third before the slow closed-loop
mode (1.4 rad/s attitude, 0.8 rad/s altitude) settles; a smoothed reference avoids it.

Scenario configuration (:data:`tricopter.control.hinf.HINF_KIND`)
-----------------------------------------------------------------
``[controller] kind = "hinf"``; every key optional, unknown keys rejected::

    [controller.hinf]
    actuator_lag_s = 0.031                  # default: slower actuator + half a sample
    integrator_shift_radps = 1e-4
    mixer_thrust_coeff_Ns2prad2 = 6e-7      # or "model" (the nominal model's b)
    mixer_reaction_ratio_Nms2prad2 = 0.0
    antiwindup = true
    antiwindup_tracking_s = 0.1
    reference_model_radps = [0, 0, 0, 0]    # free flight: [12, 12, 10, 5]
    [controller.hinf.roll]                  # likewise pitch, yaw, altitude
    bandwidth_radps = 27.0                  # any HinfWeights field; the others keep the
    effort_corner_radps = 8.66              # channel's own default
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

from .._lazy import lazy_import
from .._schema import TableReader
from ..errors import ParameterError, ValidationIssue

control = lazy_import("control")  # python-control: loaded when first used

__all__ = [
    "CHANNELS",
    "DEFAULT_ALTITUDE",
    "DEFAULT_PITCH",
    "DEFAULT_ROLL",
    "DEFAULT_YAW",
    "FREE_FLIGHT",
    "HinfConfig",
    "HinfWeights",
    "read_config",
]


CHANNELS: tuple[str, ...] = ("roll", "pitch", "yaw", "altitude")
"""Channel names, in the order of ``eta = [roll, pitch, yaw, altitude]``."""


@dataclass(frozen=True)
class HinfWeights:
    """Mixed-sensitivity weights of one channel, in acceleration units (see the module docs).

    "pos" is the channel's coordinate: an angle in rad (attitude) or the altitude in m.

    Attributes
    ----------
    w1 : float
        Gain of ``W1`` (1/rad or 1/m).
    bandwidth_radps : float
        ``w_b`` of ``W1``.
    peak_sensitivity : float
        ``M`` of ``W1`` (high-frequency sensitivity bound), > 1.
    integral_leak : float
        ``A`` of ``W1``: its pole sits at ``A w_b`` (near-integral action), in (0, 1).
    w2 : float
        Low-frequency gain of ``W2`` per unit of commanded acceleration (s²/rad or s²/m).
    effort_corner_radps : float
        ``w_lo``: where ``W2`` starts to rise (about the loop crossover).
    effort_rolloff_radps : float
        ``w_hi`` > ``w_lo``: where ``W2`` levels off at ``w2 w_hi / w_lo``.
    disturbance : float
        ``W_d``, input disturbance in rad/s² or m/s² (``J_i W_d`` N m or N at the plant input).
    noise_pos : float
        ``W_np``, noise on the measured angle (rad) or altitude (m).
    noise_rate : float
        ``W_nr``, noise on the measured rate (rad/s) or vertical speed (m/s).
    """

    w1: float = 1.0
    bandwidth_radps: float = 27.0
    peak_sensitivity: float = 2.0
    integral_leak: float = 1e-3
    w2: float = 1.0
    effort_corner_radps: float = 8.66
    effort_rolloff_radps: float = 180.0
    disturbance: float = 1.0
    noise_pos: float = 2.5e-3
    noise_rate: float = 5e-3

    def __post_init__(self) -> None:
        issues = _weights_issues(dataclasses.asdict(self))
        if issues:
            raise ParameterError(issues)

    def performance_weight(self) -> control.TransferFunction:
        """``W1(s) = w1 (s/M + w_b) / (s + A w_b)`` on the measured error."""
        wb, M, A = self.bandwidth_radps, self.peak_sensitivity, self.integral_leak
        return control.tf([self.w1 / M, self.w1 * wb], [1.0, A * wb])

    def effort_weight(self, inertia: float) -> control.TransferFunction:
        """``W2(s)`` on the command (per N m or N) for the channel inertia (kg m²) or mass (kg)."""
        lo, hi = self.effort_corner_radps, self.effort_rolloff_radps
        k = self.w2 * hi / (lo * inertia)
        return control.tf([k, k * lo], [1.0, hi])


def _weights_issues(values: dict[str, float]) -> list[ValidationIssue]:
    """Problems of a set of weight values (field name -> value), cross-field checks included."""
    issues = []
    for name, v in values.items():
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            issues.append(ValidationIssue(name, f"must be a finite number > 0, got {v!r}"))
    if issues:
        return issues
    w = SimpleNamespace(**values)
    if not w.peak_sensitivity > 1.0:
        issues.append(ValidationIssue("peak_sensitivity", f"must be > 1, got {w.peak_sensitivity!r}"))
    if not w.integral_leak < 1.0:
        issues.append(ValidationIssue("integral_leak", f"must be in (0, 1), got {w.integral_leak!r}"))
    if not w.effort_rolloff_radps > w.effort_corner_radps:
        issues.append(
            ValidationIssue(
                "effort_rolloff_radps",
                f"must be > effort_corner_radps = {w.effort_corner_radps!r}, got {w.effort_rolloff_radps!r}",
            )
        )
    return issues


# Defaults: see the module docs for the rule they follow; `tricopter design hinf` prints the rest.
_ATTITUDE_NOISE = {"noise_pos": 2.5e-3, "noise_rate": 5e-3}  # 0.15 deg, 0.3 deg/s (spec §7)
DEFAULT_ROLL = HinfWeights(
    bandwidth_radps=27.0, effort_corner_radps=8.66, effort_rolloff_radps=180.0, **_ATTITUDE_NOISE
)
DEFAULT_PITCH = HinfWeights(
    bandwidth_radps=22.8, effort_corner_radps=6.37, effort_rolloff_radps=152.0, **_ATTITUDE_NOISE
)
DEFAULT_YAW = HinfWeights(bandwidth_radps=23.1, effort_corner_radps=6.53, effort_rolloff_radps=154.0, **_ATTITUDE_NOISE)
DEFAULT_ALTITUDE = HinfWeights(
    bandwidth_radps=9.0, effort_corner_radps=0.93, effort_rolloff_radps=60.0, noise_pos=5e-3, noise_rate=1e-2
)


@dataclass(frozen=True)
class HinfConfig:
    """Configuration of the H∞ baseline.

    Attributes
    ----------
    roll, pitch, yaw, altitude : HinfWeights
        Per-channel weights.
    actuator_lag_s : float or None
        First-order actuator lag of the design plant. ``None``: the nominal model's slower
        actuator (motor or servo) plus half a control period for the zero-order hold, which is
        the spec's 31 ms for jin2017 at 500 Hz (61 ms for yang2013).
    integrator_shift_radps : float
        ``eps`` of the shift ``s -> s + eps`` of the plant integrators for the synthesis.
    mixer_thrust_coeff_Ns2prad2 : float or None
        The mixer's fixed ``b`` (spec §7: 0.6 N/(krad/s)² = 6e-7 N s²/rad², the adaptive
        controller's prior); ``None`` (``"model"`` in a scenario): the nominal model's own ``b``.
    mixer_reaction_ratio_Nms2prad2 : float
        The mixer's fixed ``r = c b`` (spec §7: 0).
    antiwindup : bool
        Back-calculation on the slow mode of each channel while the mixer saturates.
    antiwindup_tracking_s : float
        Tracking time constant ``T_t`` of the back-calculation.
    reference_model_radps : tuple of 4 float
        The second degree of freedom (0, the paper's pure error feedback, by default): per channel
        a critically damped reference model of this bandwidth
        (:func:`~tricopter.control.channels.reference_model_into`) makes the set point the errors
        are taken against, and its acceleration is fed forward through the nominal inertia, so a
        set-point step is followed as ``w² / (s + w)²`` instead of through the loop's slow mode.
    """

    roll: HinfWeights = DEFAULT_ROLL
    pitch: HinfWeights = DEFAULT_PITCH
    yaw: HinfWeights = DEFAULT_YAW
    altitude: HinfWeights = DEFAULT_ALTITUDE
    actuator_lag_s: float | None = None
    integrator_shift_radps: float = 1e-4
    mixer_thrust_coeff_Ns2prad2: float | None = 6e-7
    mixer_reaction_ratio_Nms2prad2: float = 0.0
    antiwindup: bool = True
    antiwindup_tracking_s: float = 0.1
    reference_model_radps: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        issues = []
        for name in (
            "actuator_lag_s",
            "integrator_shift_radps",
            "mixer_thrust_coeff_Ns2prad2",
            "antiwindup_tracking_s",
        ):
            v = getattr(self, name)
            optional = name in ("actuator_lag_s", "mixer_thrust_coeff_Ns2prad2")
            if (v is None and optional) or (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                continue
            issues.append(
                ValidationIssue(name, f"must be a finite number > 0{' or None' if optional else ''}, got {v!r}")
            )
        if not math.isfinite(self.mixer_reaction_ratio_Nms2prad2):
            issues.append(ValidationIssue("mixer_reaction_ratio_Nms2prad2", "must be finite"))
        w = self.reference_model_radps
        if len(w) != len(CHANNELS) or not all(isinstance(v, (int, float)) and 0.0 <= v <= 1e3 for v in w):
            issues.append(ValidationIssue("reference_model_radps", f"must be 4 numbers in [0, 1000], got {w!r}"))
        if issues:
            raise ParameterError(issues)

    @property
    def weights(self) -> tuple[HinfWeights, ...]:
        """The weights in :data:`CHANNELS` order."""
        return (self.roll, self.pitch, self.yaw, self.altitude)

    def design_inputs(self) -> HinfConfig:
        """This configuration with the settings that do not affect :func:`design_hinf` at their
        defaults (to check that a design fits a configuration)."""
        return dataclasses.replace(
            self,
            antiwindup=True,
            antiwindup_tracking_s=HinfConfig.antiwindup_tracking_s,
            reference_model_radps=HinfConfig.reference_model_radps,
        )


def _read_weights(r: TableReader, default: HinfWeights) -> HinfWeights | None:
    n_issues = len(r.issues)
    values = {f.name: r.number(f.name, getattr(default, f.name), gt=0.0) for f in dataclasses.fields(HinfWeights)}
    r.finish()
    if len(r.issues) > n_issues:
        return None
    for issue in _weights_issues(values):
        r.add_issue(issue.path, issue.message)
    return HinfWeights(**values) if len(r.issues) == n_issues else None


def read_config(reader: TableReader, defaults: HinfConfig | None = None) -> HinfConfig | None:
    """``[controller.hinf]`` (settings) with ``[controller.hinf.<channel>]`` (weights); every key
    optional (the documented default, or ``defaults``'), unknown keys rejected; None (and issues)
    when invalid."""
    r = reader.table("hinf")
    n_issues = len(r.issues)
    default = HinfConfig() if defaults is None else defaults
    values: dict[str, Any] = {name: _read_weights(r.table(name), getattr(default, name)) for name in CHANNELS}
    values["actuator_lag_s"] = r.number("actuator_lag_s", default.actuator_lag_s, gt=0.0, le=1.0)
    values["integrator_shift_radps"] = r.number("integrator_shift_radps", default.integrator_shift_radps, gt=0.0)
    key = "mixer_thrust_coeff_Ns2prad2"
    if r.raw(key) == "model":
        values[key] = None
    elif isinstance(r.raw(key), str):
        r.add_issue(key, f'must be a number > 0 or "model", got {r.raw(key)!r}')
    else:
        values[key] = r.number(key, default.mixer_thrust_coeff_Ns2prad2, gt=0.0)
    values["mixer_reaction_ratio_Nms2prad2"] = r.number(
        "mixer_reaction_ratio_Nms2prad2", default.mixer_reaction_ratio_Nms2prad2
    )
    values["antiwindup"] = r.boolean("antiwindup", default.antiwindup)
    values["antiwindup_tracking_s"] = r.number("antiwindup_tracking_s", default.antiwindup_tracking_s, gt=0.0)
    values["reference_model_radps"] = r.vector(
        "reference_model_radps", len(CHANNELS), default.reference_model_radps, ge=0.0, le=1e3
    )
    r.finish()
    return HinfConfig(**values) if len(r.issues) == n_issues else None


def _moved(weights: HinfWeights, bandwidth: float, corner: float, rolloff: float) -> HinfWeights:
    return dataclasses.replace(
        weights, bandwidth_radps=bandwidth, effort_corner_radps=corner, effort_rolloff_radps=rolloff
    )


FREE_FLIGHT = HinfConfig(
    roll=_moved(DEFAULT_ROLL, 47.25, 15.16, 315.0),
    pitch=_moved(DEFAULT_PITCH, 47.25, 13.2, 315.0),
    yaw=_moved(DEFAULT_YAW, 42.5, 12.0, 283.5),
    altitude=_moved(DEFAULT_ALTITUDE, 23.4, 2.42, 156.0),
    mixer_thrust_coeff_Ns2prad2=None,
    reference_model_radps=(12.0, 12.0, 10.0, 5.0),
)
"""The free-flight design: the paper's rule for the weights (``w_b`` and ``w_hi`` 3 and 20 times
the crossover's scale) with the effort corners moved up for crossovers of 12.3, 11.5, 10.9 and
4.9 rad/s on jin2017 (as far as the 30 ms lags allow at about 60 deg of phase margin), the mixer on
the model's ``b`` (no hidden loop gain), and the reference model as the second degree of freedom."""
