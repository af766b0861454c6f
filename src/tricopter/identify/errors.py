"""What identification refuses: a log it cannot use, said with what is missing."""

from __future__ import annotations

from ..errors import ResultsError

__all__ = ["LogError"]


class LogError(ResultsError):
    """A log that cannot be identified from: unreadable, too short, a message or a channel
    missing, or an axis never excited; the message names the log and what is missing."""

    def __init__(self, source: str, message: str):
        super().__init__(message, source=source)
