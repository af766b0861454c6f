"""Exceptions raised by tricopter.

Every error a user can cause by bad input is a subclass of a builtin exception, so callers may
catch ``ValueError`` without importing this module.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "Interrupted",
    "OutputError",
    "ParameterError",
    "ResultsError",
    "ScenarioError",
    "TricopterError",
    "ValidationIssue",
]


class TricopterError(Exception):
    """Base class of all errors raised by tricopter."""


@dataclass(frozen=True)
class ValidationIssue:
    """One problem found while validating a user file.

    Parameters
    ----------
    path : str
        Dotted key path of the offending entry, e.g. ``"vehicle.rotor.time_constant_s"``.
    message : str
        What is wrong and what is allowed, e.g. ``"must be > 0, got -1"``.
    """

    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.path} {self.message}" if self.path else self.message


class _IssuesError(TricopterError, ValueError):
    """An error carrying one or more :class:`ValidationIssue`."""

    def __init__(self, issues: list[ValidationIssue] | ValidationIssue | str, source: str = ""):
        if isinstance(issues, str):
            issues = [ValidationIssue("", issues)]
        elif isinstance(issues, ValidationIssue):
            issues = [issues]
        self.issues: tuple[ValidationIssue, ...] = tuple(issues)
        self.source = source
        head = f"{source}: " if source else ""
        if len(self.issues) == 1:
            text = head + str(self.issues[0])
        else:
            lines = "\n".join(f"  - {issue}" for issue in self.issues)
            text = f"{head}{len(self.issues)} problems:\n{lines}"
        super().__init__(text)


class ParameterError(_IssuesError):
    """Invalid vehicle, controller or model parameters."""


class ScenarioError(_IssuesError):
    """Invalid scenario file or scenario content."""


class OutputError(_IssuesError):
    """An output location that cannot be written (a file where a directory is needed, no
    permission, a read-only file system) or that another process is using."""


class ResultsError(_IssuesError):
    """A results directory that does not exist, is incomplete or holds damaged files."""


class Interrupted(TricopterError):
    """A long command stopped by the user (Ctrl-C or SIGTERM); the message says what was kept.

    Parameters
    ----------
    message : str
        What was kept and how to go on, e.g. ``"interrupted: 120 of 400 runs saved; run the
        same command to resume"``.
    """
