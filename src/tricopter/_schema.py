"""Reading and validating nested TOML tables with key-path error messages.

One mechanism serves vehicle files and scenario files. A :class:`TableReader` takes values out of
one table, checks type and range, and records a :class:`~tricopter.errors.ValidationIssue` naming
the key path, the value and the allowed range for anything wrong; :meth:`TableReader.finish`
reports keys nobody asked for. Readers keep going after an error so that one run reports every
problem in the file. What can be meant but will not do what it seems to (a trajectory that
starts metres from the vehicle) is recorded with :meth:`TableReader.warn` in a list the readers of
one file share, for the caller to warn of once the file is valid.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any

from .errors import ValidationIssue

__all__ = ["REQUIRED", "TableReader", "describe_range", "merge_tables", "shown_beyond"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


_MAX_SHOWN = 80


def _fmt(value: Any) -> str:
    """A value as a message shows it: its repr, cut to about 80 characters."""
    if isinstance(value, dict):
        return "a table"
    text = repr(value)
    if len(text) <= _MAX_SHOWN:
        return text
    return text[:_MAX_SHOWN] + (" ...]" if isinstance(value, list) else " ...")


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, dict):
        return "table"
    if isinstance(value, list):
        return "array"
    return type(value).__name__


def describe_range(gt=None, ge=None, lt=None, le=None) -> str:
    """Human-readable range such as ``"> 0"``, ``"in [0, 1]"`` or ``"any finite number"``."""
    lo = (f"({gt:g}" if gt is not None else f"[{ge:g}") if (gt is not None or ge is not None) else None
    hi = (f"{lt:g})" if lt is not None else f"{le:g}]") if (lt is not None or le is not None) else None
    if lo and hi:
        return f"in {lo}, {hi}"
    if gt is not None:
        return f"> {gt:g}"
    if ge is not None:
        return f">= {ge:g}"
    if lt is not None:
        return f"< {lt:g}"
    if le is not None:
        return f"<= {le:g}"
    return "any finite number"


def shown_beyond(value: float, bound: float, digits: int = 4) -> str:
    """``value`` with at least ``digits`` significant digits, and as many more as it takes to show on
    which side of ``bound`` it lies (3200.0004 beyond a bound of 3200 prints ``3200.0004``, not
    ``3200``)."""
    for n in range(digits, 18):
        text = f"{value:.{n}g}"
        shown = float(text)
        if shown != bound and (shown > bound) == (value > bound):
            return text
    return repr(value)


def _in_range(x: float, gt, ge, lt, le) -> bool:
    return not (
        (gt is not None and not x > gt)
        or (ge is not None and not x >= ge)
        or (lt is not None and not x < lt)
        or (le is not None and not x <= le)
    )


def merge_tables(base: dict, override: dict) -> dict:
    """Deep merge: tables merge key by key, every other value of ``override`` replaces."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge_tables(out[key], value)
        else:
            out[key] = value
    return out


class TableReader:
    """Validated access to one TOML table.

    Parameters
    ----------
    table : dict
        The parsed table.
    path : str
        Dotted key path of the table itself (``""`` for the document root).
    issues : list of ValidationIssue
        Shared list the problems are appended to.
    overrides : dict of str to (str, value), optional
        Values given elsewhere (command-line options) that replace keys of this table, as
        ``key -> (option name, value)``. The file's own value is still checked as written; the
        override is then checked with the same type and range, and its problems (and those of
        checks made with it, such as a duration that is no whole number of control periods) name
        the option, e.g. ``--duration (duration_s) must be ...``.
    warnings : list of ValidationIssue, optional
        Shared list the warnings (:meth:`warn`) are appended to; the sub-tables' readers share it
        (default: a new list).
    """

    def __init__(
        self,
        table: dict,
        path: str,
        issues: list[ValidationIssue],
        overrides: dict[str, tuple[str, Any]] | None = None,
        warnings: list[ValidationIssue] | None = None,
    ):
        self._table = table
        self.path = path
        self.issues = issues
        self.warnings = [] if warnings is None else warnings
        self._used: set[str] = set()
        self._overrides = dict(overrides or {})

    # -- helpers ---------------------------------------------------------------------------
    @property
    def data(self) -> dict:
        """The table as parsed (unchecked; for tables validated elsewhere, like overrides)."""
        return self._table

    def key_path(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.path}[{key}]"
        return f"{self.path}.{key}" if self.path else key

    def where(self, key: str | int | None) -> str:
        """The path a problem at ``key`` is reported under: the key path, or ``option (key path)``
        when an override replaced the key."""
        if key is None:
            return self.path
        if isinstance(key, str) and key in self._overrides:
            return f"{self._overrides[key][0]} ({self.key_path(key)})"
        return self.key_path(key)

    def add_issue(self, key: str | int | None, message: str) -> None:
        """Record a problem at ``key`` (or at the table itself when ``key`` is None)."""
        self.issues.append(ValidationIssue(self.where(key), message))

    def warn(self, key: str | int | None, message: str) -> None:
        """Record a warning at ``key``: input that can be meant, but will not do what it seems to."""
        self.warnings.append(ValidationIssue(self.where(key), message))

    def _issue_at(self, where: str, message: str) -> None:
        self.issues.append(ValidationIssue(where, message))

    def has(self, key: str) -> bool:
        return key in self._table

    def skip(self, key: str) -> None:
        """Count ``key`` as read (its problem reported already), so :meth:`finish` does not also
        call it unknown."""
        self._used.add(key)

    def keys(self) -> list[str]:
        return list(self._table)

    def _get(self, key: str, default: Any, expected: str) -> tuple[bool, Any]:
        self._used.add(key)
        if key not in self._table:
            if default is REQUIRED:
                self.add_issue(key, f"is required ({expected})")
                return False, None
            return False, default
        return True, self._table[key]

    def _check_number(self, where, value, expected, gt, ge, lt, le, integer) -> float | int | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self._issue_at(where, f"must be {expected}, got {_fmt(value)} ({_type_name(value)})")
            return None
        if isinstance(value, int):
            # TOML integers are unbounded: compare them exactly; one beyond a float is out of range
            if not integer and abs(value) > sys.float_info.max:
                shown = f"an integer of {len(str(abs(value)))} digits"
                self._issue_at(where, f"must be {describe_range(gt, ge, lt, le)}, got {shown}")
                return None
            if not _in_range(value, gt, ge, lt, le):
                shown = repr(value) if len(str(value)) <= 20 else f"an integer of {len(str(abs(value)))} digits"
                kind = "an integer " if integer else ""
                self._issue_at(where, f"must be {kind}{describe_range(gt, ge, lt, le)}, got {shown}")
                return None
            return value if integer else float(value)
        if not math.isfinite(value):
            self._issue_at(where, f"must be a finite number ({describe_range(gt, ge, lt, le)}), got {value!r}")
            return None
        if integer and not float(value).is_integer():
            self._issue_at(where, f"must be an integer, got {value!r}")
            return None
        if not _in_range(value, gt, ge, lt, le):
            kind = "an integer " if integer else ""
            self._issue_at(where, f"must be {kind}{describe_range(gt, ge, lt, le)}, got {value!r}")
            return None
        return int(value) if integer else float(value)

    def _read(self, key: str, default: Any, expected: str, check) -> Any:
        """The checked value of ``key`` (``check(where, value)``), or of its override, checked the
        same way after the file's own value."""
        present, value = self._get(key, default, expected)
        out = check(self.key_path(key), value) if present else value
        if key in self._overrides:
            out = check(self.where(key), self._overrides[key][1])
        return out

    # -- typed getters ---------------------------------------------------------------------
    def number(self, key: str, default: Any = REQUIRED, *, gt=None, ge=None, lt=None, le=None):
        """A finite float within the given bounds; ``None`` (and an issue) when invalid."""
        expected = f"a number {describe_range(gt, ge, lt, le)}".replace("number any finite number", "finite number")
        return self._read(
            key, default, expected, lambda where, v: self._check_number(where, v, expected, gt, ge, lt, le, False)
        )

    def integer(self, key: str, default: Any = REQUIRED, *, gt=None, ge=None, lt=None, le=None):
        """An integer within the given bounds; ``None`` (and an issue) when invalid."""
        expected = f"an integer {describe_range(gt, ge, lt, le)}".replace("integer any finite number", "integer")
        return self._read(
            key, default, expected, lambda where, v: self._check_number(where, v, expected, gt, ge, lt, le, True)
        )

    def vector(self, key: str, size: int, default: Any = REQUIRED, *, gt=None, ge=None, lt=None, le=None):
        """A tuple of ``size`` finite floats, each within the bounds."""
        expected = f"an array of {size} numbers, each {describe_range(gt, ge, lt, le)}"

        def check(where: str, value: Any) -> tuple[float, ...] | None:
            if not isinstance(value, list) or len(value) != size:
                self._issue_at(where, f"must be {expected}, got {_fmt(value)}")
                return None
            return self._check_items(where, value, gt, ge, lt, le)

        return self._read(key, default, expected, check)

    def _check_items(self, where: str, items: list, gt=None, ge=None, lt=None, le=None) -> tuple[float, ...] | None:
        """Every item a finite number in the bounds (the first bad one reported), as a tuple."""
        out = []
        for i, item in enumerate(items):
            checked = self._check_number(f"{where}[{i}]", item, "a number", gt, ge, lt, le, False)
            if checked is None:
                return None
            out.append(checked)
        return tuple(out)

    def matrix(self, key: str, rows: int, cols: int, default: Any = REQUIRED):
        """A ``rows`` x ``cols`` nested array of finite floats, as a tuple of tuples."""
        expected = f"a {rows}x{cols} array of numbers"

        def check(where: str, value: Any) -> tuple[tuple[float, ...], ...] | None:
            if (
                not isinstance(value, list)
                or len(value) != rows
                or not all(isinstance(r, list) and len(r) == cols for r in value)
            ):
                self._issue_at(where, f"must be {expected}, got {_fmt(value)}")
                return None
            out = []
            for i, row in enumerate(value):
                checked = self._check_items(f"{where}[{i}]", row)
                if checked is None:
                    return None
                out.append(checked)
            return tuple(out)

        return self._read(key, default, expected, check)

    def boolean(self, key: str, default: Any = REQUIRED):
        """A TOML boolean."""

        def check(where: str, value: Any) -> bool | None:
            if not isinstance(value, bool):
                self._issue_at(where, f"must be true or false, got {_fmt(value)} ({_type_name(value)})")
                return None
            return value

        return self._read(key, default, "true or false", check)

    def string(self, key: str, default: Any = REQUIRED, *, choices: Sequence[str] | None = None):
        """A string, optionally one of ``choices``."""
        expected = "one of " + ", ".join(repr(c) for c in choices) if choices else "a string"

        def check(where: str, value: Any) -> str | None:
            if not isinstance(value, str):
                self._issue_at(where, f"must be {expected}, got {_fmt(value)} ({_type_name(value)})")
                return None
            if choices is not None and value not in choices:
                self._issue_at(where, f"must be {expected}, got {value!r}")
                return None
            return value

        return self._read(key, default, expected, check)

    def table(self, key: str, *, required: bool = False) -> TableReader:
        """A sub-table (an empty one when absent and not required)."""
        self._used.add(key)
        value = self._table.get(key)
        if value is None:
            if required:
                self.add_issue(key, "is required (a table)")
            return TableReader({}, self.key_path(key), self.issues, warnings=self.warnings)
        if not isinstance(value, dict):
            self.add_issue(key, f"must be a table, got {_fmt(value)} ({_type_name(value)})")
            return TableReader({}, self.key_path(key), self.issues, warnings=self.warnings)
        return TableReader(value, self.key_path(key), self.issues, warnings=self.warnings)

    def raw(self, key: str, default: Any = None) -> Any:
        """The value as parsed, marked as used, unchecked (the caller checks it)."""
        self._used.add(key)
        return self._table.get(key, default)

    def tables(self, key: str) -> list[TableReader]:
        """An array of tables (``[[key]]``); empty when absent."""
        self._used.add(key)
        value = self._table.get(key)
        if value is None:
            return []
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            self.add_issue(key, f"must be an array of tables ([[{key}]]), got {_fmt(value)}")
            return []
        return [
            TableReader(v, f"{self.key_path(key)}[{i}]", self.issues, warnings=self.warnings)
            for i, v in enumerate(value)
        ]

    def finish(self) -> None:
        """Record every key of the table that no getter asked for."""
        unknown = [k for k in self._table if k not in self._used]
        allowed = ", ".join(sorted(self._used)) or "none"
        for key in unknown:
            self.add_issue(key, f"is not a known key (allowed here: {allowed})")
