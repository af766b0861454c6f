"""Vehicle parameters: immutable, validated, loaded from TOML.

A vehicle file has the form of the shipped presets (``src/tricopter/presets/*.toml``). Every key
is required (there are no silent defaults in a vehicle), unknown keys are rejected, and every value
is range-checked; all problems of a file are reported at once in a
:class:`~tricopter.errors.ParameterError` naming the key path, the value and the allowed range.
Keys ending in ``_deg`` / ``_degps`` are converted to radians here, and nowhere else.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ._schema import TableReader, merge_tables
from .errors import ParameterError, ValidationIssue
from .units import deg, rad

__all__ = [
    "PRESETS",
    "VEHICLE",
    "DragParams",
    "GeometryParams",
    "PlantEffects",
    "RotorParams",
    "ServoParams",
    "VehicleParams",
    "load_vehicle",
    "new_record",
    "new_records",
    "preset_table",
    "vehicle_from_table",
    "vehicle_record",
]

PRESETS: tuple[str, ...] = ("jin2017", "yang2013", "generic_y3")


@dataclass(frozen=True)
class GeometryParams:
    """Rotor positions in B (spec §0): rotor 1 ``(l3, -l2, h)``, 2 ``(l3, l2, h)``, 3 ``(-l1, 0, h)``."""

    l1_tail_m: float
    l2_lateral_m: float
    l3_front_m: float
    rotor_height_m: float

    @cached_property
    def rotor_positions_B_m(self) -> np.ndarray:
        """Rotor hub positions in B, shape ``(3, 3)`` (one row per rotor)."""
        h = self.rotor_height_m
        p = np.array(
            [
                [self.l3_front_m, -self.l2_lateral_m, h],
                [self.l3_front_m, self.l2_lateral_m, h],
                [-self.l1_tail_m, 0.0, h],
            ]
        )
        p.setflags(write=False)
        return p


@dataclass(frozen=True)
class RotorParams:
    """Rotor thrust ``f = k omega^2`` (N), reaction torque ``c f`` (N m), motor limits and lag."""

    thrust_coeff_Ns2prad2: float
    reaction_coeff_m: float
    speed_min_radps: float
    speed_max_radps: float
    time_constant_s: float


@dataclass(frozen=True)
class ServoParams:
    """Tail tilt servo: angle limit, rate limit and first-order lag."""

    tilt_max_rad: float
    rate_max_radps: float
    time_constant_s: float


@dataclass(frozen=True)
class DragParams:
    """Body drag against the air-relative velocity, per body axis.

    ``F_B = -linear * v_rel_B - quadratic * |v_rel_B| * v_rel_B`` applied at the centre of
    pressure, so wind also makes a torque when the centre of pressure is off the centre of mass.
    """

    linear_Nspm: tuple[float, float, float]
    quadratic_Ns2pm2: tuple[float, float, float]
    center_of_pressure_B_m: tuple[float, float, float]


@dataclass(frozen=True)
class PlantEffects:
    """Switches for effects of the truth plant that the paper's controller model drops."""

    tail_side_force: bool
    tail_reaction_pitch: bool


@dataclass(frozen=True)
class VehicleParams:
    """A complete, validated tilt-tricopter description (the truth plant's or a nominal one).

    Attributes
    ----------
    name : str
        Preset name or file stem.
    mass_kg : float
    gravity_mps2 : float
    inertia_kgm2 : tuple of tuple of float
        Inertia about the centre of mass in B, 3x3 symmetric positive definite.
    geometry, rotor, servo, drag, effects
        Sub-parameters, see their classes.
    description : str
    """

    name: str
    mass_kg: float
    gravity_mps2: float
    inertia_kgm2: tuple[tuple[float, float, float], ...]
    geometry: GeometryParams
    rotor: RotorParams
    servo: ServoParams
    drag: DragParams
    effects: PlantEffects
    description: str = field(default="", compare=False)

    @cached_property
    def J(self) -> np.ndarray:
        """Inertia matrix, shape ``(3, 3)``, kg m²."""
        j = np.array(self.inertia_kgm2, dtype=float)
        j.setflags(write=False)
        return j

    @cached_property
    def J_inv(self) -> np.ndarray:
        """Inverse inertia matrix, shape ``(3, 3)``."""
        j = np.linalg.inv(self.J)
        j.setflags(write=False)
        return j

    @cached_property
    def record(self) -> np.record:
        """The vehicle as compiled code reads it: one :data:`VEHICLE` record (read only)."""
        return vehicle_record(self)

    @property
    def reaction_ratio(self) -> float:
        """``r = c * b`` in the paper's notation (here with b in SI: N m s²/rad²)."""
        return self.rotor.reaction_coeff_m * self.rotor.thrust_coeff_Ns2prad2

    def replace(self, **changes: Any) -> VehicleParams:
        """A copy with some fields replaced by dotted names, re-validated.

        Examples
        --------
        >>> p = load_vehicle("jin2017")
        >>> p.replace(**{"mass_kg": 0.55, "rotor.thrust_coeff_Ns2prad2": 7e-7}).mass_kg
        0.55
        """
        overrides: dict[str, Any] = {}
        for dotted, value in changes.items():
            node = overrides
            *parents, leaf = dotted.split(".")
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = value
        return vehicle_from_table(merge_tables(self.to_table(), overrides), source=self.name)

    def to_table(self) -> dict[str, Any]:
        """The TOML form (``_deg`` keys in degrees), which :func:`vehicle_from_table` reads back."""
        return {
            "name": self.name,
            "description": self.description,
            "mass_kg": self.mass_kg,
            "gravity_mps2": self.gravity_mps2,
            "inertia_kgm2": [list(r) for r in self.inertia_kgm2],
            "geometry": dataclasses.asdict(self.geometry),
            "rotor": dataclasses.asdict(self.rotor),
            "servo": {
                "tilt_max_deg": float(deg(self.servo.tilt_max_rad)),
                "rate_max_degps": float(deg(self.servo.rate_max_radps)),
                "time_constant_s": self.servo.time_constant_s,
            },
            "drag": {k: list(v) for k, v in dataclasses.asdict(self.drag).items()},
            "effects": dataclasses.asdict(self.effects),
        }


VEHICLE = np.dtype(
    [
        ("mass_kg", "f8"),
        ("gravity_mps2", "f8"),
        ("J_kgm2", "f8", (3, 3)),
        ("J_inv_per_kgm2", "f8", (3, 3)),
        ("l1_tail_m", "f8"),
        ("l2_lateral_m", "f8"),
        ("l3_front_m", "f8"),
        ("rotor_height_m", "f8"),
        ("thrust_coeff_Ns2prad2", "f8"),
        ("reaction_coeff_m", "f8"),
        ("speed_min_radps", "f8"),
        ("speed_max_radps", "f8"),
        ("motor_tau_s", "f8"),
        ("tilt_max_rad", "f8"),
        ("tilt_rate_max_radps", "f8"),
        ("servo_tau_s", "f8"),
        ("drag_linear_Nspm", "f8", (3,)),
        ("drag_quadratic_Ns2pm2", "f8", (3,)),
        ("center_of_pressure_B_m", "f8", (3,)),
        ("tail_side_force", "?"),
        ("tail_reaction_pitch", "?"),
        # reciprocals, so the plant multiplies instead of dividing (a division costs ~4x a step's)
        ("inv_mass_per_kg", "f8"),
        ("inv_motor_tau_per_s", "f8"),
        ("inv_servo_tau_per_s", "f8"),
    ],
    align=True,
)
"""A vehicle as compiled code reads it (:attr:`VehicleParams.record`): the parameters under the
names of their TOML keys, the inverse inertia and the reciprocals the plant multiplies by. A batch of
vehicles is an array of these records."""


_RECORD_DTYPES: dict[np.dtype, np.dtype] = {}
_RECORD_DTYPES_BY_ID: dict[int, tuple[np.dtype, np.dtype]] = {}


def record_dtype(dtype: np.dtype) -> np.dtype:
    """The one ``numpy.record`` dtype object of a structure. Numba's dispatcher types an argument
    of a dtype object it has seen in a moment, but pays about 25 us on every call for a new, equal
    one; ``view(np.recarray)`` makes a new one each time, so every record is made with this one.

    Hashing a large nested structure (a run's record) takes about 50 us, so a dtype object seen
    before is looked up by identity (the entry keeps it alive, so its ``id`` is not reused).
    """
    hit = _RECORD_DTYPES_BY_ID.get(id(dtype))
    if hit is not None and hit[0] is dtype:
        return hit[1]
    d = np.dtype((np.record, np.dtype(dtype)))
    out = _RECORD_DTYPES.setdefault(d, d)
    if isinstance(dtype, np.dtype):
        if len(_RECORD_DTYPES_BY_ID) > 4096:  # dtype objects made on the fly: keep the memo bounded
            _RECORD_DTYPES_BY_ID.clear()
        _RECORD_DTYPES_BY_ID[id(dtype)] = (dtype, out)
    return out


def new_record(dtype: np.dtype) -> np.record:
    """A zeroed record of ``dtype`` whose fields read and write by name in Python (``rec.mass_kg``)
    and in compiled code alike; it is a view into a one-element array, so compiled code that is
    handed it updates it in place."""
    return np.zeros(1, dtype=record_dtype(dtype)).view(np.recarray)[0]


def new_records(dtype: np.dtype, n: int) -> np.recarray:
    """``n`` zeroed records of ``dtype`` whose elements read and write fields by name in Python and
    in compiled code alike (a ``numpy.recarray``)."""
    return np.zeros(n, dtype=record_dtype(dtype)).view(np.recarray)


def vehicle_record(params: VehicleParams) -> np.record:
    """A fresh :data:`VEHICLE` record of ``params`` (see :attr:`VehicleParams.record`)."""
    g, r, s, d, e = params.geometry, params.rotor, params.servo, params.drag, params.effects
    rec = new_record(VEHICLE)
    rec.mass_kg = params.mass_kg
    rec.gravity_mps2 = params.gravity_mps2
    rec.J_kgm2[:] = params.J
    rec.J_inv_per_kgm2[:] = params.J_inv
    rec.l1_tail_m, rec.l2_lateral_m, rec.l3_front_m = g.l1_tail_m, g.l2_lateral_m, g.l3_front_m
    rec.rotor_height_m = g.rotor_height_m
    rec.thrust_coeff_Ns2prad2, rec.reaction_coeff_m = r.thrust_coeff_Ns2prad2, r.reaction_coeff_m
    rec.speed_min_radps, rec.speed_max_radps = r.speed_min_radps, r.speed_max_radps
    rec.motor_tau_s = r.time_constant_s
    rec.tilt_max_rad, rec.tilt_rate_max_radps, rec.servo_tau_s = s.tilt_max_rad, s.rate_max_radps, s.time_constant_s
    rec.drag_linear_Nspm[:] = d.linear_Nspm
    rec.drag_quadratic_Ns2pm2[:] = d.quadratic_Ns2pm2
    rec.center_of_pressure_B_m[:] = d.center_of_pressure_B_m
    rec.tail_side_force, rec.tail_reaction_pitch = e.tail_side_force, e.tail_reaction_pitch
    rec.inv_mass_per_kg = 1.0 / params.mass_kg
    rec.inv_motor_tau_per_s = 1.0 / r.time_constant_s
    rec.inv_servo_tau_per_s = 1.0 / s.time_constant_s
    return rec


MASS_RANGE_KG = (1e-3, 1e3)
INERTIA_RANGE_KGM2 = (1e-7, 1e3)
ARM_RANGE_M = (1e-3, 100.0)
LAG_RANGE_S = (1e-4, 10.0)
THRUST_COEFF_MAX = 1.0
"""Physical ranges of a vehicle file: a tricopter of a gram to a tonne, arms of a millimetre to 100 m,
actuator lags of 0.1 ms to 10 s. Beyond them the designs (an H∞ synthesis, an LQR) are so badly
scaled that they run for minutes or never return, and no real tricopter is there."""


def _read_vehicle(r: TableReader) -> VehicleParams | None:
    name = r.string("name")
    description = r.string("description", "")
    mass = r.number("mass_kg", ge=MASS_RANGE_KG[0], le=MASS_RANGE_KG[1])
    gravity = r.number("gravity_mps2", ge=0.1, le=100.0)
    inertia = r.matrix("inertia_kgm2", 3, 3)
    if inertia is not None:
        j = np.array(inertia)
        if not np.allclose(j, j.T, rtol=1e-9, atol=1e-12 * np.abs(j).max()):
            r.add_issue("inertia_kgm2", f"must be symmetric, got {inertia}")
        else:
            eig = np.linalg.eigvalsh(j)
            if eig.min() <= 0.0:
                r.add_issue("inertia_kgm2", f"must be positive definite, got eigenvalues {eig.tolist()}")
            elif eig.min() < INERTIA_RANGE_KGM2[0] or eig.max() > INERTIA_RANGE_KGM2[1]:
                lo, hi = INERTIA_RANGE_KGM2
                r.add_issue("inertia_kgm2", f"principal moments must be in [{lo:g}, {hi:g}] kg m², got {eig.tolist()}")
            elif eig[0] + eig[1] < eig[2] * (1.0 - 1e-9):
                r.add_issue(
                    "inertia_kgm2",
                    "principal moments must satisfy the triangle inequality of a rigid body "
                    f"(J1 + J2 >= J3), got {eig.tolist()}",
                )

    g = r.table("geometry", required=True)
    geometry = GeometryParams(
        l1_tail_m=g.number("l1_tail_m", ge=ARM_RANGE_M[0], le=ARM_RANGE_M[1]),
        l2_lateral_m=g.number("l2_lateral_m", ge=ARM_RANGE_M[0], le=ARM_RANGE_M[1]),
        l3_front_m=g.number("l3_front_m", ge=ARM_RANGE_M[0], le=ARM_RANGE_M[1]),
        rotor_height_m=g.number("rotor_height_m", ge=-10.0, le=10.0),
    )
    g.finish()

    t = r.table("rotor", required=True)
    rotor = RotorParams(
        thrust_coeff_Ns2prad2=t.number("thrust_coeff_Ns2prad2", gt=0.0, le=THRUST_COEFF_MAX),
        reaction_coeff_m=t.number("reaction_coeff_m", ge=0.0, lt=1.0),
        speed_min_radps=t.number("speed_min_radps", ge=0.0),
        speed_max_radps=t.number("speed_max_radps", gt=0.0, le=1e5),
        time_constant_s=t.number("time_constant_s", ge=LAG_RANGE_S[0], le=LAG_RANGE_S[1]),
    )
    if rotor.speed_min_radps is not None and rotor.speed_max_radps is not None:
        if not rotor.speed_min_radps < rotor.speed_max_radps:
            t.add_issue(
                "speed_max_radps",
                f"must be > speed_min_radps = {rotor.speed_min_radps:g}, got {rotor.speed_max_radps:g}",
            )
    t.finish()

    s = r.table("servo", required=True)
    tilt_max = s.number("tilt_max_deg", gt=0.0, lt=90.0)
    rate_max = s.number("rate_max_degps", gt=0.0)
    servo = ServoParams(
        tilt_max_rad=None if tilt_max is None else float(rad(tilt_max)),
        rate_max_radps=None if rate_max is None else float(rad(rate_max)),
        time_constant_s=s.number("time_constant_s", ge=LAG_RANGE_S[0], le=LAG_RANGE_S[1]),
    )
    s.finish()

    d = r.table("drag", required=True)
    drag = DragParams(
        linear_Nspm=d.vector("linear_Nspm", 3, ge=0.0),
        quadratic_Ns2pm2=d.vector("quadratic_Ns2pm2", 3, ge=0.0),
        center_of_pressure_B_m=d.vector("center_of_pressure_B_m", 3, ge=-10.0, le=10.0),
    )
    d.finish()

    e = r.table("effects", required=True)
    effects = PlantEffects(
        tail_side_force=e.boolean("tail_side_force"),
        tail_reaction_pitch=e.boolean("tail_reaction_pitch"),
    )
    e.finish()
    r.finish()
    if r.issues:
        return None
    return VehicleParams(
        name=name,
        description=description,
        mass_kg=mass,
        gravity_mps2=gravity,
        inertia_kgm2=inertia,
        geometry=geometry,
        rotor=rotor,
        servo=servo,
        drag=drag,
        effects=effects,
    )


def vehicle_from_table(table: dict[str, Any], *, source: str = "", path: str = "") -> VehicleParams:
    """Validate a parsed vehicle table.

    Parameters
    ----------
    table : dict
        Parsed TOML of the preset form.
    source : str
        Where the table came from, for the error message.
    path : str
        Key path prefix of the table inside a larger document (e.g. ``"vehicle"``).

    Raises
    ------
    ParameterError
        Listing every problem with its key path.
    """
    issues: list[ValidationIssue] = []
    params = _read_vehicle(TableReader(table, path, issues))
    if issues or params is None:
        raise ParameterError(issues, source=source)
    return params


def preset_table(name: str) -> dict[str, Any]:
    """The parsed TOML table of a shipped preset."""
    if name not in PRESETS:
        raise ParameterError(
            ValidationIssue("vehicle.preset", f"must be one of {', '.join(map(repr, PRESETS))}, got {name!r}")
        )
    text = resources.files("tricopter.presets").joinpath(f"{name}.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


MAX_FILE_BYTES = 10_000_000
"""Largest scenario, vehicle or sweep file read (a bigger one is refused, not read into memory)."""


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; every way it can fail is a :class:`~tricopter.errors.ScenarioError` naming
    the file and the reason (missing, a directory, unreadable, too large, not UTF-8 text, or a TOML
    syntax error with its line)."""
    import stat

    from .errors import ScenarioError

    path = Path(path)
    if "\x00" in str(path):
        raise ScenarioError("is not a usable path: it holds a NUL character", source=repr(str(path)))
    try:
        info = path.stat()
        if stat.S_ISDIR(info.st_mode):
            raise ScenarioError("is a directory, not a TOML file", source=str(path))
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError("is not a regular file (a device, pipe or socket), not a TOML file", source=str(path))
        if info.st_size > MAX_FILE_BYTES:
            raise ScenarioError(
                f"is {info.st_size:,} bytes; a TOML file here is at most {MAX_FILE_BYTES:,}", source=str(path)
            )
        data = path.read_bytes()
    except OSError as exc:
        # missing, no permission, a symlink loop, a name too long, an I/O error ...
        raise ScenarioError(f"cannot read file: {exc.strerror or exc}", source=str(path)) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ScenarioError(
            f"is not UTF-8 text (byte 0x{data[exc.start]:02x} at line {line}, column {column}); "
            "TOML files must be UTF-8",
            source=str(path),
        ) from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"is not valid TOML: {exc}", source=str(path)) from None
    except RecursionError:
        table = None
    if table is None or _depth(table) > MAX_NESTING:
        raise ScenarioError(f"nests arrays and tables more than {MAX_NESTING} levels deep", source=str(path))
    return table


MAX_NESTING = 32
"""Deepest nesting of arrays and tables a TOML file here may have."""


def _depth(value: Any, level: int = 0) -> int:
    if level > MAX_NESTING:
        return level
    if isinstance(value, dict):
        return max((_depth(v, level + 1) for v in value.values()), default=level + 1)
    if isinstance(value, list):
        return max((_depth(v, level + 1) for v in value), default=level + 1)
    return level


def _may_exist(path: str | Path) -> bool:
    """Whether ``path`` exists, or cannot be looked at (then :func:`read_toml` says why)."""
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return True


def load_vehicle(
    preset_or_path: str | Path,
    overrides: dict[str, Any] | None = None,
) -> VehicleParams:
    """Load a shipped preset by name, or a vehicle TOML file, with optional overrides.

    Parameters
    ----------
    preset_or_path : str or Path
        ``"jin2017"``, ``"yang2013"`` or the path of a vehicle file.
    overrides : dict, optional
        Nested table merged over the file before validation, e.g.
        ``{"rotor": {"thrust_coeff_Ns2prad2": 7e-7}}``.

    Returns
    -------
    VehicleParams
    """
    if isinstance(preset_or_path, str) and preset_or_path in PRESETS:
        table, source = preset_table(preset_or_path), preset_or_path
    elif not _may_exist(preset_or_path):
        from .errors import ScenarioError

        raise ScenarioError(
            f"is neither a preset ({', '.join(PRESETS)}) nor an existing vehicle file", source=str(preset_or_path)
        )
    else:
        table, source = read_toml(Path(preset_or_path)), str(preset_or_path)
    if overrides:
        table = merge_tables(table, overrides)
    return vehicle_from_table(table, source=source)


__all__.append("read_toml")
