"""The robot cell and the specimen: where the robot may go, and what it carries.

One description serves the clearance checks of the mapping and the program validator, the
kinetics (masses and inertias of the prosthesis) and, later, the controller's clearance alarms:
:mod:`cell.cell` (floor, pedestal, keep-out boxes, margin, tracker pose; TOML),
:mod:`cell.links` (the M-20iA's links as capsules), :mod:`cell.prosthesis` and
:mod:`cell.specimen` (clamp, bone, prosthesis on the flange), :mod:`cell.clearance` (compiled
distances and the minimum clearance of a joint trajectory).
"""
