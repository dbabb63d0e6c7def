"""The plant: the controller that *executes* programs in simulation, with its own constants.

The planner predicts with :class:`~instruments.fanuc.controller_model.ControllerSettings`'
defaults (assumptions, see that module). A real controller's constants are unknown and differ;
so tests, benchmarks and the demo execute programs on a *plant*: the same controller model with
constants drawn from a stated plausible range (:data:`PLANT_RANGES`). Nothing that builds or
corrects programs reads a plant: the refinement (``program/refine.py``) sees only the runs it
produces, as it will see only the real robot's joint stream or tracker poses.

API (also used by the simulated controller, ``instruments/fanuc/sim.py``)::

    rng = np.random.default_rng(7)
    plant = draw_plant(rng)                 # PlantConstants, every constant from PLANT_RANGES
    save_plant(plant, "plant.toml")         # TOML, table [plant], SI units (s)
    plant = load_plant("plant.toml")        # validated; bad files raise InputFormatError
    run = simulate(program, settings=plant.controller_settings())

Units: seconds; the ITP period is not drawn (8 ms on R-30iA/iB, fanuc.md §4).
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humrep_lab import __version__
from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_write
from instruments.fanuc.controller_model import ControllerSettings

PLANT_RANGES: dict[str, tuple[float, float]] = {
    "min_segment_s": (0.012, 0.040),
    "accel_time_s": (0.064, 0.128),
    "lookahead": (2, 8),
    "cnt_overlap_scale": (0.8, 1.0),
    "fine_settle_s": (0.008, 0.048),
}
"""Plausible range (inclusive) of each drawn constant. Line processing time 12–40 ms around the
unverified "≈24 ms between points" (Aliaj 2020 §2.6; 1.5–5 ITP periods). Acceleration filter
64–128 ms at ACC100 (8–16 ITP periods; FANUC's are not public): the model's default joint
acceleration limit is v_max / τ, so τ also bounds the joint accelerations;
beyond 128 ms the jumping jacks the study replayed within its goals on this robot would exceed
it, so such a plant is not plausible. Look-ahead 2–8 motion lines (FANUC reads ahead, no public
depth). CNT overlap 80–100 % of the filter length (below 100 % every CNT point adds the rest of
the filter length as a gap: the robot slows at each point). FINE settle 1–6 ITP periods.
``round_time_to_itp`` is drawn True or False (the vendor rounding claim is unverified)."""

_INT_FIELDS = ("lookahead",)
_BOOL_FIELDS = ("round_time_to_itp",)
_WHOLE = ("lookahead", "seed")


@dataclass(frozen=True)
class PlantConstants:
    """The constants of one simulated controller (s; ``lookahead`` in motion lines)."""

    min_segment_s: float
    accel_time_s: float
    lookahead: int
    cnt_overlap_scale: float
    fine_settle_s: float
    round_time_to_itp: bool
    itp_s: float = 0.008
    seed: int | None = None
    """The seed it was drawn with (provenance only)."""

    def __post_init__(self) -> None:
        for name, (lo, hi) in PLANT_RANGES.items():
            v = getattr(self, name)
            if not (np.isfinite(v) and lo <= v <= hi):
                raise InputFormatError(f"{v!r} is outside the plant range", field=name,
                                       expected=f"{lo}..{hi}")
        if not isinstance(self.lookahead, int):
            raise InputFormatError(f"{self.lookahead!r}", field="lookahead",
                                   expected="an integer")
        if not isinstance(self.round_time_to_itp, bool):
            raise InputFormatError(f"{self.round_time_to_itp!r}", field="round_time_to_itp",
                                   expected="true or false")
        if not (np.isfinite(self.itp_s) and 0.001 <= self.itp_s <= 0.05):
            raise InputFormatError(f"{self.itp_s!r}", field="itp_s", expected="0.001..0.05 s")

    def controller_settings(self, **overrides: object) -> ControllerSettings:
        """The controller model's settings for this plant (other settings at their defaults,
        or as given in ``overrides``, e.g. ``T_flange_tcp``)."""
        return ControllerSettings(
            itp_s=self.itp_s, accel_time_s=self.accel_time_s, lookahead=self.lookahead,
            min_segment_s=self.min_segment_s, round_time_to_itp=self.round_time_to_itp,
            fine_settle_s=self.fine_settle_s, cnt_overlap_scale=self.cnt_overlap_scale,
            **overrides)  # type: ignore[arg-type]

    def as_dict(self) -> dict:
        """JSON/TOML-able fields."""
        return dataclasses.asdict(self)


def draw_plant(rng: np.random.Generator, seed: int | None = None) -> PlantConstants:
    """A plant with every constant drawn uniformly from :data:`PLANT_RANGES` (``lookahead``
    uniform over the integers, ``round_time_to_itp`` a fair coin); times rounded to 0.1 ms."""
    v: dict[str, object] = {}
    for name, (lo, hi) in PLANT_RANGES.items():
        if name in _INT_FIELDS:
            v[name] = int(rng.integers(int(lo), int(hi) + 1))
        else:
            v[name] = round(float(rng.uniform(lo, hi)), 4)
    v["round_time_to_itp"] = bool(rng.integers(0, 2))
    return PlantConstants(seed=seed, **v)  # type: ignore[arg-type]


def random_plant(seed: int) -> PlantConstants:
    """``draw_plant(numpy.random.default_rng(seed), seed)``."""
    return draw_plant(np.random.default_rng(seed), seed=seed)


def save_plant(plant: PlantConstants, path: str | Path) -> Path:
    """Write ``path`` (TOML, table ``[plant]``, written atomically); returns the path."""
    path = Path(path)
    lines = ["# humrep_lab simulated controller (plant) constants, SI units (s).",
             "# Ground truth for simulation only: planning and refinement never read it.",
             f'humrep_lab_version = "{__version__}"', "", "[plant]"]
    for name, value in plant.as_dict().items():
        if value is None:
            continue
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, int):
            text = str(value)
        else:
            text = repr(float(value))
        lines.append(f"{name} = {text}")
    lines += ["", "[ranges]"] + [f"{k} = [{lo!r}, {hi!r}]" for k, (lo, hi) in
                                 PLANT_RANGES.items()]
    with atomic_write(path) as f:
        f.write("\n".join(lines) + "\n")
    return path


def load_plant(path: str | Path) -> PlantConstants:
    """Read a plant TOML (:func:`save_plant`); raises :class:`InputFormatError` naming the file
    and field for a missing file, bad TOML, a missing or unknown field or a value out of range."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputFormatError("no such file", path=path) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputFormatError(f"not TOML ({exc})", path=path) from None
    table = doc.get("plant")
    if not isinstance(table, dict):
        raise InputFormatError("no [plant] table", path=path, expected="humrep sim plant output")
    fields = {f.name: f for f in dataclasses.fields(PlantConstants)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise InputFormatError(f"unknown field(s) {', '.join(unknown)}", path=path,
                               field=f"plant.{unknown[0]}", expected=", ".join(fields))
    missing = [n for n, f in fields.items() if n not in table
               and f.default is dataclasses.MISSING]
    if missing:
        raise InputFormatError("missing", path=path, field=f"plant.{missing[0]}")
    values = dict(table)
    for name, v in values.items():
        bad = ((name in _BOOL_FIELDS and not isinstance(v, bool))
               or (name in _WHOLE and (isinstance(v, bool) or not isinstance(v, int)))
               or (name not in (*_BOOL_FIELDS, *_WHOLE)
                   and (isinstance(v, bool) or not isinstance(v, int | float))))
        if bad:
            raise InputFormatError(f"{v!r} has the wrong type", path=path, field=f"plant.{name}")
        if name not in (*_BOOL_FIELDS, *_WHOLE):
            values[name] = float(v)
    try:
        return PlantConstants(**values)
    except InputFormatError as exc:
        raise InputFormatError(exc.problem, path=path, field=f"plant.{exc.field}",
                               expected=exc.expected) from None


__all__ = ["PLANT_RANGES", "PlantConstants", "draw_plant", "load_plant", "random_plant",
           "save_plant"]
