"""Metrics and figures of simulation results (matplotlib is imported only by ``plots``)."""

from .metrics import CHANNELS, error_stats, recovery_time, tracking_errors, tracking_metrics

__all__ = ["CHANNELS", "error_stats", "recovery_time", "tracking_errors", "tracking_metrics"]
