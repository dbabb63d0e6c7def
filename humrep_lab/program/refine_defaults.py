"""Defaults of the refinement that the command line shows as well: plain constants, no heavy
imports, so that ``humrep program --help`` states them without loading numpy."""

VIRTUAL_ITERATIONS = 6
"""Refinements on the controller model identified from the runs so far before each refined robot
run (``RefineSettings.virtual_iterations``). On the four real trials × 48 simulated plants
(``bench_refine``, 2026-12-18, before the loads' rows below) 6 met every goal within 3 robot
refinements on 108 of the 116 cells whose desired stays within the plant's acceleration limits
and 143 of 192 in all, against 101 and 129 without, 131 of those 143 after the first
refinement (58 of 129 without): fewer robot runs, i.e. fewer load cycles on the specimen, for
5-6 s of computation per cell (median; at most 26 s)."""

VIRTUAL_LOAD_WEIGHT = 3.0
"""Weight of the interface loads' error as rows of the virtual iterations' update
(``RefineSettings.virtual_load_weight``; ``program/load_learning.py``): on the identified
model the operator is close to the "plant" and a run costs nothing, so the loads' goal can be
learnt there directly. Same benchmark (2026-12-18): every goal on 109 of the 116 cells within
limits and 146 of 192 in all, 133 of them after the first refinement, against 108, 143 and 131
with 0; the worst load's error at peak of the kept run 5.9 % against 6.2 % (median over the
cells within limits). The cost: 10 % more computation in all (median per cell 5.1 s against
5.7 s; at most 35 s against 26 s). Weight 10 lost 1 cell within limits and 2 in all on the
first 60 cells."""
