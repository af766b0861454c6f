"""Shipped vehicle presets (TOML data files): jin2017, yang2013, generic_y3 (a 1 kg Y-tricopter for ArduPilot SITL)."""
