"""Defaults of the refinement that the command line shows as well: plain constants, no heavy
imports, so that ``humrep program --help`` states them without loading numpy."""

VIRTUAL_ITERATIONS = 6
"""Refinements on the controller model identified from the runs so far before each refined
robot run (``RefineSettings.virtual_iterations``). On the four real trials × 48 simulated
plants (``bench_refine``, 2026-12-18) 6 met every goal within 3 robot refinements on 108 of
the 116 cells whose desired stays within the plant's acceleration limits and 143 of 192 in
all, against 101 and 129 without, 131 of those 143 after the first refinement (58 of 129
without): fewer robot runs, i.e. fewer load cycles on the specimen, for 5-6 s of computation
per cell (median; at most 26 s)."""
