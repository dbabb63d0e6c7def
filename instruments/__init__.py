"""Instrument drivers and simulators (FANUC controller, Optotrak tracker)."""
