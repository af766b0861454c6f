"""Reproductions of the papers' experiments: ``tricopter.experiments.jin2017`` and ``.yang2013``."""

__all__: list[str] = []
