"""Shipped vehicle presets (TOML data files): jin2017, yang2013."""
