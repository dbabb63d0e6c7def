"""Reports of verified trials: trend plots, summary tables and the library boxplots.

Input is the verification folder of a trial (one per trial):

- ``verification.json``: ``nmae_percent`` ``{VAR: {ML, AP, IS, magnitude_of_difference,
  difference_of_magnitudes}}``, ``goals_percent`` ``{pose, velocity, acceleration}``,
  ``pass`` ``{VAR: bool}``, ``alignment``, ``window`` ``{start_s, end_s}``, ``settings``,
  ``humrep_lab_version`` and optionally ``activity`` (else inferred from the folder name);
- ``signals.parquet``: ``t`` (s) and ``{desired,achieved}_{VAR}_{ML,AP,IS}`` in SI units;
- optionally ``kinetics.parquet`` (``t``, ``{src}_axial_force_N``, ``{src}_bending_moment_Nm``,
  ``{src}_torsional_moment_Nm``) and ``kinetics.json`` (``errors`` ``{QUANTITY: {nmae_percent,
  error_at_peak_percent, span}}``).

:func:`trial_report` writes, per trial, one PNG per kinematic variable (desired vs achieved per
thorax axis and magnitude, and their difference), ``kinetics.png`` when kinetics are present, a
self-contained ``index.html`` (images embedded as ``data:`` URIs, inline CSS) and
``summary.json`` beside copies of the input JSON files. :func:`library_report` writes the
boxplots of the study's Figs 5–8 for our data (nMAE and span per activity, variable and axis;
kinetic nMAE/error-at-peak and load span), ``summary.csv``/``summary.parquet`` (one row per
trial × variable × axis), ``kinetics_summary.csv`` when any trial has kinetics, ``summary.json``
and ``index.html``.

Spans (the nMAE normaliser, Fig 6) are those of the desired signal within the statistics
window: max − min per axis, and max − min of the Euclidean norm for the magnitude. A
``"span"`` object in ``verification.json`` (``{VAR: {ML, AP, IS, magnitude}}``, SI units),
when present, is used instead. Every file is written atomically; plots use the Agg backend.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from humrep_lab import __version__
from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_path, atomic_write, json_safe, write_json
from humrep_lab.motion.activities import Activity, parse_activity
from humrep_lab.verify.metrics import GOAL_OF, GOALS_PERCENT, LOAD_GOAL_PERCENT, METRICS
from humrep_lab.verify.signals import AXES, VARIABLES

KINETIC_QUANTITIES: tuple[str, ...] = ("axial_force", "bending_moment", "torsional_moment")
ACTIVITY_ORDER: tuple[str, ...] = tuple(a.value for a in Activity)

VERIFICATION_FILE = "verification.json"
SIGNALS_FILE = "signals.parquet"
KINETICS_FILE = "kinetics.parquet"
KINETICS_JSON = "kinetics.json"
MARKER_FILE = ".humrep_report"      # marks a folder written by this module ("trial"/"library")

# SI -> display: (factor, unit)
UNITS: dict[str, tuple[float, str]] = {
    "position": (1000.0, "mm"),
    "orientation": (180.0 / math.pi, "deg"),
    "linear_velocity": (1000.0, "mm/s"),
    "angular_velocity": (180.0 / math.pi, "deg/s"),
    "linear_acceleration": (1.0, "m/s²"),
    "angular_acceleration": (180.0 / math.pi, "deg/s²"),
}
KINETIC_COLUMNS: dict[str, str] = {
    "axial_force": "axial_force_N",
    "bending_moment": "bending_moment_Nm",
    "torsional_moment": "torsional_moment_Nm",
}
KINETIC_UNITS: dict[str, str] = {
    "axial_force": "N", "bending_moment": "N·m", "torsional_moment": "N·m",
}
_LABELS: dict[str, str] = {
    "ML": "ML", "AP": "AP", "IS": "IS",
    "magnitude_of_difference": "‖Δ‖", "difference_of_magnitudes": "Δ‖·‖", "magnitude": "‖·‖",
}
_ACTIVITY_COLOURS: dict[str, str] = {
    "JJ": "#1f77b4", "JL": "#2ca02c", "JO": "#d62728", "IR": "#9467bd", "GENERIC": "#7f7f7f",
}
_GOLD = "#d4a017"
_DPI = 100


def _title(name: str) -> str:
    return name.replace("_", " ")


# -- loading ------------------------------------------------------------------------------------
@dataclass
class TrialData:
    """One verification folder, read and checked.

    ``nmae`` maps variable → component → percent (NaN when not given); ``spans`` maps
    variable → ``ML``/``AP``/``IS``/``magnitude`` → span of the desired signal in SI units;
    ``goals`` maps variable → its goal in percent; ``passed`` variable → bool or None.
    """

    directory: Path
    name: str
    activity: str
    verification: dict[str, Any]
    nmae: dict[str, dict[str, float]]
    goals: dict[str, float]
    passed: dict[str, bool | None]
    spans: dict[str, dict[str, float]]
    window: tuple[float, float] | None
    signals: pd.DataFrame | None = None
    kinetics: pd.DataFrame | None = None
    kinetics_info: dict[str, Any] | None = None
    kinetics_errors: dict[str, dict[str, float]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def variables(self) -> list[str]:
        """The kinematic variables this trial reports, in the standard order."""
        return [v for v in VARIABLES if v in self.nmae]


def _read_json(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputFormatError(f"cannot read: {exc.strerror or exc}", path=path) from None
    except UnicodeDecodeError as exc:
        raise InputFormatError(f"not UTF-8 text (byte {exc.start})", path=path,
                               expected="a JSON object") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputFormatError(f"malformed JSON: {exc.msg} at column {exc.colno}", path=path,
                               line=exc.lineno, expected="a JSON object") from None
    if not isinstance(data, dict):
        raise InputFormatError(f"top level is a JSON {type(data).__name__}", path=path,
                               expected="a JSON object")
    return data


def _number(value: Any, path: Path, fieldname: str) -> float:
    """A JSON number as float; ``null`` is NaN; anything else is an error."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputFormatError(f"{value!r} is not a number", path=path, field=fieldname,
                               expected="a number or null")
    return float(value)


def _mapping(value: Any, path: Path, fieldname: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InputFormatError(f"is a JSON {type(value).__name__}", path=path, field=fieldname,
                               expected="a JSON object")
    return value


def _activity(data: Mapping[str, Any], directory: Path, path: Path) -> str:
    if "activity" in data and data["activity"] is not None:
        try:
            return parse_activity(str(data["activity"])).value
        except InputFormatError as exc:
            raise InputFormatError(exc.problem, path=path, field="activity",
                                   expected=exc.expected) from None
    for text in (directory.name, *reversed(directory.parts[:-1]), str(data.get("desired", ""))):
        act = parse_activity(text, strict=False)
        if act is not Activity.GENERIC:
            return act.value
    return Activity.GENERIC.value


def _trial_name(data: Mapping[str, Any]) -> str:
    """The desired trial's file name without its format suffixes ("" if not recorded): the
    report's title names the trial, not the folder it was written to."""
    desired = str(data.get("desired") or "")
    if not desired or desired == "desired":
        return ""
    name = Path(desired).name
    for suffix in (".smoothFrames.txt", "._V3D.c3d.txt", ".parquet", ".csv", ".amc", ".c3d"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def _read_parquet(path: Path) -> pd.DataFrame:
    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for a bad file
        raise InputFormatError(f"cannot read Parquet: {exc}".splitlines()[0], path=path) from None
    if "t" not in df.columns:
        raise InputFormatError("no column 't'", path=path, expected="a time column 't' in s")
    return df


def _window_mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None:
        return np.ones(len(t), dtype=bool)
    mask = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    return mask if mask.sum() >= 2 else np.ones(len(t), dtype=bool)


def _signal(df: pd.DataFrame | None, src: str, var: str) -> np.ndarray | None:
    """The (N, 3) signal ``src`` of ``var`` in SI units, or None if a column is missing."""
    if df is None:
        return None
    cols = [f"{src}_{var}_{ax}" for ax in AXES]
    if not all(c in df.columns for c in cols):
        return None
    return df[cols].to_numpy(dtype=float)


def _spans_from_signals(df: pd.DataFrame | None, window: tuple[float, float] | None,
                        variables: Iterable[str]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for var in variables:
        d = _signal(df, "desired", var)
        if d is None or df is None:
            out[var] = {k: math.nan for k in (*AXES, "magnitude")}
            continue
        if "in_window" in df.columns:       # the whole record with the window marked
            d = d[df["in_window"].to_numpy(dtype=bool)]
        else:                               # older files: the window's rows (or times)
            d = d[_window_mask(df["t"].to_numpy(dtype=float), window)]
        with np.errstate(invalid="ignore"):
            spans = {ax: float(np.nanmax(d[:, j]) - np.nanmin(d[:, j]))
                     for j, ax in enumerate(AXES)}
            mag = np.linalg.norm(d, axis=1)
            spans["magnitude"] = float(np.nanmax(mag) - np.nanmin(mag))
        out[var] = spans
    return out


def load_trial(directory: str | Path, name: str | None = None) -> TrialData:
    """Read and check the verification folder ``directory`` (see the module docstring).

    ``verification.json`` must exist and hold ``nmae_percent`` for at least one known
    variable; ``signals.parquet`` and the kinetics files are optional (their absence is noted).
    Raises :class:`InputFormatError` naming the file and field for anything malformed.
    """
    directory = Path(directory)
    path = directory / VERIFICATION_FILE
    if not path.is_file():
        raise InputFormatError(f"no {VERIFICATION_FILE} in this folder", path=directory,
                               expected="a verification folder")
    data = _read_json(path)
    if "nmae_percent" not in data:
        raise InputFormatError("missing", path=path, field="nmae_percent",
                               expected="{VARIABLE: {ML, AP, IS, magnitude_of_difference, "
                                        "difference_of_magnitudes}}")
    raw = _mapping(data["nmae_percent"], path, "nmae_percent")
    nmae: dict[str, dict[str, float]] = {}
    for var in VARIABLES:
        if var not in raw:
            continue
        comps = _mapping(raw[var], path, f"nmae_percent.{var}")
        nmae[var] = {c: _number(comps.get(c), path, f"nmae_percent.{var}.{c}")
                     for c in METRICS}
    if not nmae:
        raise InputFormatError("no known variable", path=path, field="nmae_percent",
                               expected="keys among " + ", ".join(VARIABLES))
    goals_raw = _mapping(data.get("goals_percent") or {}, path, "goals_percent")
    group_goal = {g: _number(goals_raw.get(g, d), path, f"goals_percent.{g}")
                  for g, d in GOALS_PERCENT.items()}
    goals = {var: group_goal[GOAL_OF[var]] for var in nmae}
    pass_raw = _mapping(data.get("pass") or {}, path, "pass")
    passed: dict[str, bool | None] = {}
    for var in nmae:
        value = pass_raw.get(var)
        if value is not None and not isinstance(value, bool):
            raise InputFormatError(f"{value!r} is not a boolean", path=path,
                                   field=f"pass.{var}", expected="true or false")
        passed[var] = value
    window: tuple[float, float] | None = None
    if isinstance(data.get("window"), dict):
        w = data["window"]
        start = _number(w.get("start_s"), path, "window.start_s")
        end = _number(w.get("end_s"), path, "window.end_s")
        if math.isfinite(start) and math.isfinite(end):
            window = (start, end)
    notes: list[str] = []
    signals = None
    if (directory / SIGNALS_FILE).is_file():
        signals = _read_parquet(directory / SIGNALS_FILE)
    else:
        notes.append(f"no {SIGNALS_FILE}: trend plots and spans are not available")
    if isinstance(data.get("span"), dict):
        spans = {var: {k: _number(_mapping(data["span"].get(var) or {}, path,
                                           f"span.{var}").get(k), path, f"span.{var}.{k}")
                       for k in (*AXES, "magnitude")} for var in nmae}
    else:
        spans = _spans_from_signals(signals, window, nmae)
    kinetics = None
    if (directory / KINETICS_FILE).is_file():
        kinetics = _read_parquet(directory / KINETICS_FILE)
    kin_info = None
    kin_errors: dict[str, dict[str, float]] = {}
    if (directory / KINETICS_JSON).is_file():
        kpath = directory / KINETICS_JSON
        kin_info = _read_json(kpath)
        errors = _mapping(kin_info.get("errors") or {}, kpath, "errors")
        for q in KINETIC_QUANTITIES:
            if q in errors:
                e = _mapping(errors[q], kpath, f"errors.{q}")
                kin_errors[q] = {k: _number(e.get(k), kpath, f"errors.{q}.{k}")
                                 for k in ("nmae_percent", "error_at_peak_percent", "span")}
    if kinetics is None and kin_info is None:
        notes.append("no kinetics")
    return TrialData(
        directory=directory, name=name or _trial_name(data) or directory.name,
        activity=_activity(data, directory, path), verification=data, nmae=nmae,
        goals=goals, passed=passed, spans=spans, window=window, signals=signals,
        kinetics=kinetics, kinetics_info=kin_info, kinetics_errors=kin_errors, notes=notes)


def find_verification_dirs(root: str | Path, *, exclude: Sequence[str | Path] = ()) -> list[Path]:
    """Verification folders at or below ``root`` (folders holding a ``verification.json``),
    sorted. Folders written by :func:`trial_report` (the copies it keeps) and the folders in
    ``exclude`` (except ``root`` itself) with everything below them are skipped. Raises
    :class:`InputFormatError` if ``root`` is not a folder or holds none."""
    root = Path(root)
    if not root.exists():
        raise InputFormatError("does not exist", path=root,
                               expected="a folder of verification folders")
    if not root.is_dir():
        raise InputFormatError("is not a folder", path=root,
                               expected="a folder of verification folders")
    excluded = {Path(p).resolve() for p in exclude} - {root.resolve()}   # never the root
    found: list[Path] = []
    for here, dirs, files in os.walk(root):
        here_path = Path(here)
        if here_path.resolve() in excluded or _is_trial_report(here_path):
            dirs[:] = []
            continue
        dirs.sort()
        if VERIFICATION_FILE in files:
            found.append(here_path)
    if not found:
        raise InputFormatError(f"no {VERIFICATION_FILE} found in this folder or below",
                               path=root, expected="a folder of verification folders")
    return sorted(found)


def _is_trial_report(directory: Path) -> bool:
    marker = directory / MARKER_FILE
    try:
        return marker.is_file() and marker.read_text(encoding="utf-8").strip() == "trial"
    except OSError:
        return False


# -- output helpers -----------------------------------------------------------------------------

def _write_text(path: Path, text: str) -> None:
    with atomic_write(path, encoding="utf-8") as f:
        f.write(text)


def _copy(src: Path, dst: Path) -> None:
    if src.resolve() == dst.resolve():
        return
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=_DPI, format="png")
    finally:
        plt.close(fig)
    return path


def _fmt(value: float | None, digits: int = 2) -> str:
    if value is None or not math.isfinite(value):
        return "—"
    return f"{value:.{digits}f}"


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:1.5em;
color:#222;max-width:1500px}
h1{font-size:1.4em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5em 0;font-size:.92em}
th,td{border:1px solid #bbb;padding:.25em .6em;text-align:right}
th{background:#eee}td.name,th.name{text-align:left}
td.ok{background:#d8f0d8}td.bad{background:#f6d0d0;font-weight:bold}
td.pass{background:#3a9d3a;color:#fff;font-weight:bold;text-align:center}
td.fail{background:#c0392b;color:#fff;font-weight:bold;text-align:center}
td.na{color:#888;text-align:center}
img{max-width:100%;border:1px solid #ddd;margin:.4em 0}
pre{background:#f6f6f6;padding:.6em;overflow:auto;font-size:.85em}
.note{color:#8a5a00}.meta{color:#555;font-size:.9em}
"""


def _page(title: str, body: str) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n<body>\n"
            f"<h1>{html.escape(title)}</h1>\n{body}\n<p class=\"meta\">written by humrep_lab "
            f"{html.escape(__version__)} (humrep report)</p>\n</body></html>\n")


def _figure_html(path: Path, caption: str) -> str:
    return (f"<figure><img alt=\"{html.escape(caption)}\" src=\"{_data_uri(path)}\">"
            f"<figcaption>{html.escape(caption)} ({html.escape(path.name)})</figcaption>"
            "</figure>\n")


def _pass_cell(value: bool | None) -> str:
    if value is None:
        return "<td class=\"na\">—</td>"
    return "<td class=\"pass\">PASS</td>" if value else "<td class=\"fail\">FAIL</td>"


def _nmae_cell(value: float, goal: float) -> str:
    if not math.isfinite(value):
        return "<td class=\"na\">—</td>"
    cls = "ok" if not math.isfinite(goal) or value <= goal else "bad"
    return f"<td class=\"{cls}\">{_fmt(value)}</td>"


# -- trial figures ------------------------------------------------------------------------------
def _few_ticks(ax: Any) -> None:
    """At most ~5 ticks per axis: as readable, and half the drawing time of the default."""
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(5))


def _shade_outside(ax: Any, t: np.ndarray, window: tuple[float, float] | None) -> None:
    if window is None or len(t) == 0:
        return
    if t[0] < window[0]:
        ax.axvspan(t[0], window[0], color="0.85", lw=0)
    if t[-1] > window[1]:
        ax.axvspan(window[1], t[-1], color="0.85", lw=0)


def _variable_figure(trial: TrialData, var: str, path: Path) -> Path | None:
    """Desired vs achieved ``var`` per thorax axis and magnitude (top), achieved − desired
    (bottom); the grey band is outside the statistics window."""
    df = trial.signals
    d = _signal(df, "desired", var)
    a = _signal(df, "achieved", var)
    if df is None or d is None or a is None:
        return None
    plt = _pyplot()
    factor, unit = UNITS[var]
    t = df["t"].to_numpy(dtype=float)
    d, a = d * factor, a * factor
    goal = trial.goals[var]
    nm = trial.nmae[var]
    fig, axs = plt.subplots(2, 4, figsize=(15, 6.5), sharex=True)
    fig.subplots_adjust(left=0.055, right=0.99, bottom=0.08, top=0.88, wspace=0.32,
                        hspace=0.1)     # fixed layout: constrained layout doubles the time
    series = [(d[:, j], a[:, j], ax_name) for j, ax_name in enumerate(AXES)]
    series.append((np.linalg.norm(d, axis=1), np.linalg.norm(a, axis=1), "magnitude"))
    for col, (ds, as_, comp) in enumerate(series):
        top, bottom = axs[0, col], axs[1, col]
        for ax in (top, bottom):
            _shade_outside(ax, t, trial.window)
            _few_ticks(ax)
            ax.grid(True, alpha=0.3)
        top.plot(t, ds, color="k", lw=1.4, label="desired")
        top.plot(t, as_, color="tab:orange", lw=1.1, ls="--", label="achieved")
        bottom.plot(t, as_ - ds, color="tab:red", lw=1)
        bottom.axhline(0, color="k", lw=0.6)
        if comp == "magnitude":
            vals = [nm["magnitude_of_difference"], nm["difference_of_magnitudes"]]
            head = (f"‖·‖  nMAE ‖Δ‖ {_fmt(vals[0])} %, Δ‖·‖ {_fmt(vals[1])} %")
            worst = max((v for v in vals if math.isfinite(v)), default=math.nan)
            top.set_ylabel(f"‖{_title(var)}‖ ({unit})")
            bottom.set_ylabel(f"‖achieved‖ − ‖desired‖ ({unit})")
        else:
            worst = nm[comp]
            head = f"{comp}  nMAE {_fmt(worst)} %"
            top.set_ylabel(f"{_title(var)} {comp} ({unit})")
            bottom.set_ylabel(f"achieved − desired ({unit})")
        bad = math.isfinite(worst) and math.isfinite(goal) and worst > goal
        top.set_title(head, fontsize=10, color="tab:red" if bad else "k")
        bottom.set_xlabel("time (s)")
    axs[0, 0].legend(loc="best", fontsize=8)
    verdict = {True: "PASS", False: "FAIL", None: "no verdict"}[trial.passed.get(var)]
    fig.suptitle(f"{trial.name} ({trial.activity}): {_title(var)}, "
                 f"{trial.verification.get('axes', 'thorax')} axes — goal {_fmt(goal, 0)} %, "
                 f"{verdict}; grey: outside the statistics window", fontsize=11)
    return _save(fig, path)


def _angles_figure(trial: TrialData, path: Path) -> Path | None:
    """ISB humerothoracic angles (plane of elevation, elevation, axial rotation) of desired and
    achieved, relative to the initial thorax axes the verification used (top), and their
    difference (bottom)."""
    from humrep_lab.verify.angles import humerothoracic_angles, thorax_isb_from_axes

    df = trial.signals
    A = trial.verification.get("R_axes_lab")
    cols = [f"hum_r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    if df is None or A is None or trial.verification.get("axes") != "thorax" or not all(
            f"{src}_{c}" in df for src in ("desired", "achieved") for c in cols):
        return None
    T = thorax_isb_from_axes(np.asarray(A, dtype=float))
    t = df["t"].to_numpy(dtype=float)
    ang = {src: np.degrees(humerothoracic_angles(
        T, df[[f"{src}_{c}" for c in cols]].to_numpy(dtype=float).reshape(-1, 3, 3)))
        for src in ("desired", "achieved")}
    plt = _pyplot()
    fig, axs = plt.subplots(2, 3, figsize=(13, 5.5), sharex=True)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.09, top=0.86, wspace=0.28, hspace=0.1)
    for k, label in enumerate(("plane of elevation", "elevation", "axial rotation")):
        top, bottom = axs[0, k], axs[1, k]
        for ax in (top, bottom):
            _shade_outside(ax, t, trial.window)
            _few_ticks(ax)
            ax.grid(True, alpha=0.3)
        top.plot(t, ang["desired"][:, k], color="k", lw=1.4, label="desired")
        top.plot(t, ang["achieved"][:, k], color="tab:orange", lw=1.1, ls="--", label="achieved")
        diff = ang["achieved"][:, k] - ang["desired"][:, k]
        bottom.plot(t, diff, color="tab:red", lw=1)
        bottom.axhline(0, color="k", lw=0.6)
        top.set_title(f"{label}  mean |Δ| {_fmt(float(np.mean(np.abs(diff))))} deg", fontsize=10)
        top.set_ylabel(f"{label} (deg)")
        bottom.set_ylabel("achieved − desired (deg)")
        bottom.set_xlabel("time (s)")
    axs[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{trial.name} ({trial.activity}): ISB humerothoracic angles (Y-X-Y) relative "
                 "to the initial thorax; plane and axial rotation are ill-defined near 0 "
                 "elevation", fontsize=11)
    return _save(fig, path)


def _kinetics_figure(trial: TrialData, path: Path) -> Path | None:
    """Desired vs achieved axial force, bending and torsional moment (top) and difference."""
    df = trial.kinetics
    if df is None:
        return None
    present = [q for q in KINETIC_QUANTITIES
               if f"desired_{KINETIC_COLUMNS[q]}" in df.columns
               and f"achieved_{KINETIC_COLUMNS[q]}" in df.columns]
    if not present:
        return None
    plt = _pyplot()
    t = df["t"].to_numpy(dtype=float)
    fig, axs = plt.subplots(2, len(present), figsize=(5 * len(present), 6.5), sharex=True,
                            squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.99, bottom=0.08, top=0.88, wspace=0.32, hspace=0.1)
    for col, q in enumerate(present):
        d = df[f"desired_{KINETIC_COLUMNS[q]}"].to_numpy(dtype=float)
        a = df[f"achieved_{KINETIC_COLUMNS[q]}"].to_numpy(dtype=float)
        unit = KINETIC_UNITS[q]
        top, bottom = axs[0, col], axs[1, col]
        for ax in (top, bottom):
            _shade_outside(ax, t, trial.window)
            _few_ticks(ax)
            ax.grid(True, alpha=0.3)
        top.plot(t, d, color="k", lw=1.4, label="desired")
        top.plot(t, a, color="tab:orange", lw=1.1, ls="--", label="achieved")
        bottom.plot(t, a - d, color="tab:red", lw=1)
        bottom.axhline(0, color="k", lw=0.6)
        e = trial.kinetics_errors.get(q, {})
        top.set_title(f"{_title(q)}  nMAE {_fmt(e.get('nmae_percent'))} %, at peak "
                      f"{_fmt(e.get('error_at_peak_percent'))} %", fontsize=10)
        top.set_ylabel(f"{_title(q)} ({unit})")
        bottom.set_ylabel(f"achieved − desired ({unit})")
        bottom.set_xlabel("time (s)")
    axs[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{trial.name} ({trial.activity}): loads at the bone–implant interface; "
                 "grey: outside the statistics window", fontsize=11)
    return _save(fig, path)


# -- trial report -------------------------------------------------------------------------------
def _trial_summary(trial: TrialData, figures: Sequence[str]) -> dict[str, Any]:
    v = trial.verification
    spans_display = {
        var: {k: s * UNITS[var][0] for k, s in trial.spans[var].items()} for var in trial.spans}
    return {
        "report": "trial",
        "trial": trial.name,
        "activity": trial.activity,
        "verification_dir": str(trial.directory),
        "desired": v.get("desired"),
        "achieved": v.get("achieved"),
        "frames": v.get("frames"),
        "window": v.get("window"),
        "alignment": v.get("alignment"),
        "axes": v.get("axes"),
        "nmae_percent": v.get("nmae_percent"),
        "goals_percent": v.get("goals_percent"),
        "pass": v.get("pass"),
        "all_pass": (all(trial.passed.values())
                     if trial.passed and None not in trial.passed.values() else None),
        "span_si": trial.spans,
        "span_display": spans_display,
        "span_units": {var: UNITS[var][1] for var in trial.spans},
        "kinetics_errors": trial.kinetics_errors or None,
        "humrep_lab_version": v.get("humrep_lab_version"),
        "report_humrep_lab_version": __version__,
        "figures": list(figures),
        "notes": trial.notes,
    }


def _alignment_html(alignment: Any) -> str:
    if not isinstance(alignment, dict) or not alignment:
        return "<p class=\"note\">no alignment recorded</p>\n"
    rows = []
    labels = {"offset_s": ("time offset", "s", 4), "rate": ("rate (achieved/desired)", "", 4),
              "yaw_deg": ("yaw", "deg", 3), "correlation": ("correlation", "", 4)}
    for key, (label, unit, digits) in labels.items():
        if key in alignment:
            val = alignment[key]
            text = _fmt(val, digits) if isinstance(val, int | float) else html.escape(str(val))
            rows.append(f"<tr><td class=\"name\">{label}</td><td>{text}</td>"
                        f"<td class=\"name\">{unit}</td></tr>")
    tr = alignment.get("translation_m")
    if isinstance(tr, list) and all(isinstance(x, int | float) for x in tr):
        text = ", ".join(_fmt(1000 * x, 2) for x in tr)
        rows.append(f"<tr><td class=\"name\">translation</td><td>{text}</td>"
                    "<td class=\"name\">mm</td></tr>")
    for key, val in alignment.items():
        if key not in labels and key != "translation_m":
            rows.append(f"<tr><td class=\"name\">{html.escape(str(key))}</td>"
                        f"<td>{html.escape(json.dumps(json_safe(val)))}</td><td></td></tr>")
    return ("<table><tr><th class=\"name\">alignment</th><th>value</th><th class=\"name\">unit"
            "</th></tr>\n" + "\n".join(rows) + "</table>\n")


def _tempo_html(tempo: Any, calibration: Any) -> str:
    """The tempo error (fitted rate, not absorbed) and, with trusted frames, the calibration
    error a spatial fit would have absorbed."""
    out = ""
    if isinstance(tempo, dict) and isinstance(tempo.get("error_percent"), int | float):
        ok = bool(tempo.get("pass"))
        out += (f"<p>Tempo error {_fmt(tempo['error_percent'], 3)} % (goal ±"
                f"{_fmt(tempo.get('goal_percent'), 1)} %): <span class=\"{'ok' if ok else 'bad'}"
                f"\">{'PASS' if ok else 'FAIL'}</span>; compared with clock "
                f"{html.escape(str(tempo.get('clock')))} (rate used "
                f"{_fmt(tempo.get('used_rate'), 5)}).</p>\n")
    if isinstance(calibration, dict) and isinstance(calibration.get("yaw_deg"), int | float):
        out += (f"<p>Frames trusted (no spatial fit); calibration error a fit would absorb: yaw "
                f"{_fmt(calibration['yaw_deg'], 3)} deg, translation "
                f"{_fmt(calibration.get('translation_mm_norm'), 2)} mm.</p>\n")
    return out


def _nmae_table_html(trial: TrialData) -> str:
    head = "".join(f"<th>{html.escape(_LABELS[c])}</th>" for c in METRICS)
    rows = []
    for var in trial.variables:
        goal = trial.goals[var]
        cells = "".join(_nmae_cell(trial.nmae[var][c], goal) for c in METRICS)
        rows.append(f"<tr><td class=\"name\">{_title(var)}</td>{cells}<td>{_fmt(goal, 0)}</td>"
                    f"{_pass_cell(trial.passed[var])}</tr>")
    return ("<table><tr><th class=\"name\">nMAE (%)</th>" + head + "<th>goal (%)</th>"
            "<th>verdict</th></tr>\n" + "\n".join(rows) + "</table>\n"
            "<p class=\"meta\">‖Δ‖: magnitude of the difference; Δ‖·‖: difference of the "
            "magnitudes. Green: at or under the goal; red: over it. Normalised by the span of "
            "the desired signal.</p>\n")


def _span_table_html(trial: TrialData) -> str:
    rows = []
    for var in trial.variables:
        factor, unit = UNITS[var]
        cells = "".join(f"<td>{_fmt(trial.spans[var][k] * factor, 3)}</td>"
                        for k in (*AXES, "magnitude"))
        rows.append(f"<tr><td class=\"name\">{_title(var)}</td>{cells}"
                    f"<td class=\"name\">{html.escape(unit)}</td></tr>")
    return ("<table><tr><th class=\"name\">span of desired</th><th>ML</th><th>AP</th>"
            "<th>IS</th><th>‖·‖</th><th class=\"name\">unit</th></tr>\n" + "\n".join(rows)
            + "</table>\n")


def _kinetics_table_html(trial: TrialData) -> str:
    if not trial.kinetics_errors:
        if trial.kinetics is not None:
            return "<p class=\"note\">kinetics trends only (no kinetics.json)</p>\n"
        return "<p class=\"note\">no kinetics for this trial</p>\n"
    rows = []
    for q in KINETIC_QUANTITIES:
        if q in trial.kinetics_errors:
            e = trial.kinetics_errors[q]
            rows.append(f"<tr><td class=\"name\">{_title(q)}</td>"
                        f"{_nmae_cell(e['nmae_percent'], LOAD_GOAL_PERCENT)}"
                        f"{_nmae_cell(e['error_at_peak_percent'], LOAD_GOAL_PERCENT)}"
                        f"<td>{_fmt(e['span'], 3)}</td>"
                        f"<td class=\"name\">{html.escape(KINETIC_UNITS[q])}</td></tr>")
    return (f"<p>Goal for the loads: nMAE and error at peak each within {LOAD_GOAL_PERCENT:g} %."
            "</p>\n<table><tr><th class=\"name\">load</th><th>nMAE (%)</th>"
            "<th>error at peak (%)</th>"
            "<th>span</th><th class=\"name\">unit</th></tr>\n" + "\n".join(rows)
            + "</table>\n")


def _context(directory: Path) -> dict | None:
    """``context.json`` of a verification folder (joints vs limits, mapping, program), or None
    when absent or unreadable (older folders)."""
    from humrep_lab.verify.context import CONTEXT_FILE, load_json_object

    return load_json_object(directory / CONTEXT_FILE)


def _joints_figure(directory: Path, context: dict | None, trial_name: str, path: Path
                   ) -> Path | None:
    """Achieved joint positions (FANUC convention, deg) between their limits (top) and joint
    speeds as a fraction of their limits (bottom), from ``joints.parquet``."""
    from humrep_lab.robot.conventions import urdf_to_fanuc
    from humrep_lab.robot.limits import velocity_utilisation
    from humrep_lab.robot.model import m20ia
    from humrep_lab.verify.context import JOINT_NAMES, JOINTS_FILE

    f = directory / JOINTS_FILE
    if context is None or context.get("joints") is None or not f.is_file():
        return None
    try:
        df = pd.read_parquet(f)
        t = df["t"].to_numpy(dtype=float)
        q = df[[f"q{j + 1}" for j in range(6)]].to_numpy(dtype=float)
    except Exception:          # an unreadable joints file: no figure, the table still shows
        return None
    lim = m20ia().limits
    qf = np.degrees(urdf_to_fanuc(q))
    util = velocity_utilisation(np.gradient(q, t, axis=0), lim) if len(t) > 1 else None
    plt = _pyplot()
    fig, axs = plt.subplots(2, 6, figsize=(15, 5), sharex=True)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.1, top=0.86, wspace=0.45, hspace=0.12)
    for j, name in enumerate(JOINT_NAMES):
        top, bottom = axs[0, j], axs[1, j]
        top.plot(t, qf[:, j], color="tab:orange", lw=1)
        for v in (lim.lower[j], lim.upper[j]):
            top.axhline(np.degrees(v), color="tab:red", lw=0.8, ls="--")
        top.set_title(name, fontsize=10)
        if util is not None:
            bottom.plot(t, 100 * util[:, j], color="tab:blue", lw=1)
        bottom.axhline(100, color="tab:red", lw=0.8, ls="--")
        bottom.set_ylim(0, 110)
        bottom.set_xlabel("time (s)")
        for ax in (top, bottom):
            _few_ticks(ax)
            ax.grid(True, alpha=0.3)
    axs[0, 0].set_ylabel("position (deg, FANUC)")
    axs[1, 0].set_ylabel("speed / limit (%)")
    fig.suptitle(f"{trial_name}: achieved joints against their limits (red dashed)",
                 fontsize=11)
    return _save(fig, path)


def _context_html(context: dict | None) -> str:
    """Tables: joints against their limits, the mapping and the program."""
    if context is None:
        return ("<p class=\"note\">no context.json: joints against their limits, the mapping "
                "and the program are not available (humrep verify with --mapping writes it)</p>\n")
    parts = []
    joints = context.get("joints")
    if isinstance(joints, dict):
        head = ("<tr><th>joint</th><th>used (deg)</th><th>limits (deg)</th><th>closest to a "
                "limit (deg)</th><th>peak speed (deg/s)</th><th>limit (deg/s)</th><th>speed / "
                "limit</th></tr>")
        rows = []
        for name, j in joints.items():
            u = j.get("peak_speed_utilisation")
            ok = u is not None and u <= 1.0 and (j.get("min_margin_deg") or 0) >= 0
            rows.append(
                f"<tr><th class=\"name\">{html.escape(name)}</th>"
                f"<td>{_fmt(j.get('min_deg'), 1)} … {_fmt(j.get('max_deg'), 1)}</td>"
                f"<td>{_fmt(j.get('lower_deg'), 1)} … {_fmt(j.get('upper_deg'), 1)}</td>"
                f"<td>{_fmt(j.get('min_margin_deg'), 1)}</td>"
                f"<td>{_fmt(j.get('peak_speed_deg_s'), 1)}</td>"
                f"<td>{_fmt(j.get('speed_limit_deg_s'), 0)}</td>"
                f"<td class=\"{'pass' if ok else 'fail'}\">"
                f"{'—' if u is None else f'{100 * u:.0f} %'}</td></tr>")
        parts.append("<h3>Joints against their limits</h3>\n<table>" + head + "".join(rows)
                     + "</table>\n")
    for key, title in (("mapping", "Mapping"), ("program", "Program")):
        doc = context.get(key)
        if isinstance(doc, dict):
            parts.append(f"<h3>{title}</h3>\n<table>" + "".join(
                f"<tr><th class=\"name\">{html.escape(k)}</th><td class=\"name\">"
                f"{html.escape(json.dumps(json_safe(v)) if isinstance(v, dict | list) else str(v))}"
                "</td></tr>" for k, v in doc.items() if v is not None) + "</table>\n")
    return "".join(parts) or "<p class=\"note\">context.json is empty</p>\n"


def trial_report(verification_dir: str | Path, out_dir: str | Path | None = None, *,
                 name: str | None = None) -> Path:
    """Write the report of one verification folder; return the path of its ``index.html``.

    ``out_dir`` defaults to ``<verification_dir>/report``. Written there: ``<variable>.png``
    for each kinematic variable with signals (desired vs achieved per thorax axis and
    magnitude, plus the difference), ``kinetics.png`` when ``kinetics.parquet`` exists, copies
    of ``verification.json``/``kinetics.json``, ``summary.json`` (the input numbers plus spans)
    and a self-contained ``index.html``. ``name`` is the trial's name in titles (default: the
    desired trial's file name from ``verification.json``, else the folder name).
    """
    trial = load_trial(verification_dir, name=name)
    out = Path(out_dir) if out_dir is not None else trial.directory / "report"
    if out.exists() and not out.is_dir():
        raise InputFormatError("exists and is not a folder", path=out, field="--out",
                               expected="a folder for the report")
    out.mkdir(parents=True, exist_ok=True)
    same = out.resolve() == trial.directory.resolve()
    figures: list[tuple[Path, str]] = []
    for var in trial.variables:
        p = _variable_figure(trial, var, out / f"{var}.png")
        if p is not None:
            figures.append((p, f"{_title(var)}: desired vs achieved per thorax axis and "
                               "magnitude; bottom row achieved − desired"))
    ap = _angles_figure(trial, out / "humerothoracic_angles.png")
    if ap is not None:
        figures.append((ap, "ISB humerothoracic angles: plane of elevation, elevation, axial "
                            "rotation (desired vs achieved), beside the rotation vectors"))
    kp = _kinetics_figure(trial, out / "kinetics.png")
    if kp is not None:
        figures.append((kp, "kinetics: axial force, bending and torsional moment"))
    context = _context(trial.directory)
    jp = _joints_figure(trial.directory, context, trial.name, out / "joints.png")
    if jp is not None:
        figures.append((jp, "achieved joint positions and speeds against their limits"))
    summary = _trial_summary(trial, [p.name for p, _ in figures])
    write_json(out / "summary.json", summary)
    _copy(trial.directory / VERIFICATION_FILE, out / VERIFICATION_FILE)
    if context is not None:
        write_json(out / "context.json", context)
    if trial.kinetics_info is not None:
        _copy(trial.directory / KINETICS_JSON, out / KINETICS_JSON)

    v = trial.verification
    window = v.get("window") if isinstance(v.get("window"), dict) else {}
    facts = [
        ("activity", trial.activity),
        ("desired", v.get("desired", "—")), ("achieved", v.get("achieved", "—")),
        ("frames", v.get("frames", "—")),
        ("statistics window",
         f"{_fmt(window.get('start_s'), 3)} … {_fmt(window.get('end_s'), 3)} s"
         if window else "—"),
        ("axes", v.get("axes", "—")),
        ("verification by", f"humrep_lab {v.get('humrep_lab_version', '?')}"),
        ("verification folder", str(trial.directory)),
    ]
    body = ["<table>" + "".join(
        f"<tr><th class=\"name\">{html.escape(k)}</th><td class=\"name\">"
        f"{html.escape(str(val))}</td></tr>" for k, val in facts) + "</table>\n"]
    body += [f"<p class=\"note\">{html.escape(n)}</p>\n" for n in trial.notes
             if n != "no kinetics"]
    body.append("<h2>Kinematic error (normalised MAE)</h2>\n" + _nmae_table_html(trial))
    body.append("<h2>Normaliser: span of the desired motion</h2>\n" + _span_table_html(trial))
    body.append("<h2>Temporal and spatial alignment</h2>\n" + _alignment_html(v.get("alignment")))
    body.append(_tempo_html(v.get("tempo"), v.get("calibration_error")))
    body.append("<h2>Kinetics</h2>\n" + _kinetics_table_html(trial))
    body.append("<h2>Robot, mapping and program</h2>\n" + _context_html(context))
    body.append("<h2>Trends</h2>\n")
    body += [_figure_html(p, cap) for p, cap in figures] or [
        "<p class=\"note\">no signals to plot</p>\n"]
    body.append("<h2>Settings</h2>\n<pre>" + html.escape(json.dumps(
        json_safe(v.get("settings", {})), indent=2, sort_keys=True)) + "</pre>\n")
    body.append("<p class=\"meta\">machine-readable: summary.json, verification.json"
                + (", kinetics.json" if trial.kinetics_info is not None else "") + "</p>\n")
    index = out / "index.html"
    _write_text(index, _page(f"Verification of {trial.name}", "".join(body)))
    if not same:
        _write_text(out / MARKER_FILE, "trial\n")
    return index


# -- library report -----------------------------------------------------------------------------
def summary_table(trials: Sequence[TrialData]) -> pd.DataFrame:
    """One row per trial × variable × component (``ML``, ``AP``, ``IS``,
    ``magnitude_of_difference``, ``difference_of_magnitudes``): nMAE, goal, whether the value
    is within the goal, the variable's verdict, the span (display units) and the alignment."""
    rows: list[dict[str, Any]] = []
    for tr in trials:
        al = tr.verification.get("alignment") if isinstance(
            tr.verification.get("alignment"), dict) else {}
        for var in tr.variables:
            factor, unit = UNITS[var]
            for comp in METRICS:
                value = tr.nmae[var][comp]
                span_key = comp if comp in AXES else "magnitude"
                span = tr.spans[var][span_key]
                rows.append({
                    "trial": tr.name, "activity": tr.activity, "variable": var, "axis": comp,
                    "nmae_percent": value, "goal_percent": tr.goals[var],
                    "within_goal": (bool(value <= tr.goals[var])
                                    if math.isfinite(value) else None),
                    "pass": tr.passed[var],
                    "span": span * factor, "span_unit": unit, "span_si": span,
                    "offset_s": al.get("offset_s"), "rate": al.get("rate"),
                    "verification_dir": str(tr.directory),
                })
    df = pd.DataFrame(rows)
    for col in ("nmae_percent", "goal_percent", "span", "span_si", "offset_s", "rate"):
        if col in df.columns:
            df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
    for col in ("within_goal", "pass"):
        if col in df.columns:
            df[col] = df[col].astype("boolean")
    return df


def kinetics_table(trials: Sequence[TrialData]) -> pd.DataFrame:
    """One row per trial × kinetic quantity with nMAE, error at peak and span."""
    rows = [{"trial": tr.name, "activity": tr.activity, "quantity": q,
             "nmae_percent": e["nmae_percent"],
             "error_at_peak_percent": e["error_at_peak_percent"],
             "span": e["span"], "span_unit": KINETIC_UNITS[q],
             "verification_dir": str(tr.directory)}
            for tr in trials for q, e in tr.kinetics_errors.items()]
    return pd.DataFrame(rows, columns=["trial", "activity", "quantity", "nmae_percent",
                                       "error_at_peak_percent", "span", "span_unit",
                                       "verification_dir"])


def _activities(df: pd.DataFrame) -> list[str]:
    present = set(df["activity"]) if len(df) else set()
    return [a for a in ACTIVITY_ORDER if a in present]


def _grouped_boxes(ax: Any, groups: Sequence[str], activities: Sequence[str],
                   values: Any, *, hatch_second: Sequence[str] | None = None) -> None:
    """Boxes at x = group, one per activity side by side, with the points on top.
    ``values(group, activity)`` returns the finite numbers of that box."""
    rng = np.random.default_rng(0)
    n = len(activities)
    width = 0.8 / max(n, 1)
    for gi, group in enumerate(groups):
        for ai, act in enumerate(activities):
            data = np.asarray(values(group, act), dtype=float)
            data = data[np.isfinite(data)]
            if data.size == 0:
                continue
            x = gi + (ai - (n - 1) / 2) * width
            colour = _ACTIVITY_COLOURS.get(act, "#7f7f7f")
            bp = ax.boxplot([data], positions=[x], widths=width * 0.85, patch_artist=True,
                            showfliers=False, manage_ticks=False)
            for box in bp["boxes"]:
                box.set(facecolor=colour, alpha=0.35, edgecolor=colour)
                if hatch_second is not None and group in hatch_second:
                    box.set(facecolor="white", alpha=1.0, hatch="///", lw=1.6)
            for key in ("whiskers", "caps", "medians"):
                for line in bp[key]:
                    line.set(color=colour if key != "medians" else "k")
            jitter = rng.uniform(-width * 0.25, width * 0.25, data.size)
            ax.scatter(x + jitter, data, s=9, color=colour, zorder=3, edgecolor="none")
    ax.set_xticks(range(len(groups)))
    ax.set_xticklabels([_LABELS.get(g, _title(g)) for g in groups])
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.grid(True, axis="y", alpha=0.3)


def _activity_legend(fig: Any, activities: Sequence[str]) -> None:
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=_ACTIVITY_COLOURS.get(a, "#7f7f7f"), alpha=0.5,
                     label=f"{a} ({Activity(a).description})") for a in activities]
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0),
               ncol=max(len(handles), 1), fontsize=9, frameon=False)


def _nmae_boxplots(df: pd.DataFrame, path: Path) -> Path:
    """Fig 5: nMAE per activity, variable and axis, gold lines at the goals."""
    plt = _pyplot()
    acts = _activities(df)
    fig, axs = plt.subplots(3, 2, figsize=(14, 12))
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.07, top=0.94, wspace=0.16, hspace=0.25)
    for i, var in enumerate(VARIABLES):
        ax = axs[i // 2, i % 2]
        sub = df[df["variable"] == var]
        if len(sub):
            _grouped_boxes(ax, METRICS, acts, lambda c, a, sub=sub: sub.loc[
                (sub["axis"] == c) & (sub["activity"] == a), "nmae_percent"])
            goal = float(sub["goal_percent"].iloc[0])
            title = _title(var)
            if math.isfinite(goal):
                ax.axhline(goal, color=_GOLD, lw=2.5, zorder=1)
                title += f" — goal {goal:g} % (gold line)"
            top = np.nanmax([sub["nmae_percent"].max(), goal if math.isfinite(goal) else 0])
            ax.set_ylim(0, 1.1 * top if math.isfinite(top) and top > 0 else 1)
        else:
            title = _title(var)
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(title, fontsize=11)
        ax.set_ylabel("normalised MAE (%)")
    _activity_legend(fig, acts)
    fig.suptitle("Normalised MAE per activity, variable and thorax axis "
                 "(‖Δ‖: magnitude of difference, Δ‖·‖: difference of magnitudes)", fontsize=12)
    return _save(fig, path)


def _span_boxplots(df: pd.DataFrame, path: Path) -> Path:
    """Fig 6: span of the desired motion per activity, variable and axis (display units)."""
    plt = _pyplot()
    acts = _activities(df)
    fig, axs = plt.subplots(3, 2, figsize=(14, 12))
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.07, top=0.94, wspace=0.16, hspace=0.25)
    groups = (*AXES, "magnitude")
    for i, var in enumerate(VARIABLES):
        ax = axs[i // 2, i % 2]
        sub = df[df["variable"] == var]
        if len(sub):
            def values(c: str, a: str, sub: pd.DataFrame = sub) -> Any:
                key = "magnitude_of_difference" if c == "magnitude" else c
                return sub.loc[(sub["axis"] == key) & (sub["activity"] == a), "span"]
            _grouped_boxes(ax, groups, acts, values)
        else:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        ax.set_ylim(bottom=0)
        ax.set_title(_title(var), fontsize=11)
        ax.set_ylabel(f"span ({UNITS[var][1]})")
    _activity_legend(fig, acts)
    fig.suptitle("Span of the desired motion (max − min in the statistics window; ‖·‖: of the "
                 "Euclidean norm)", fontsize=12)
    return _save(fig, path)


def _kinetics_error_boxplots(kdf: pd.DataFrame, path: Path) -> Path:
    """Fig 7: kinetic nMAE (filled) and error at peak (hatched) per activity and load."""
    plt = _pyplot()
    acts = _activities(kdf)
    fig, axs = plt.subplots(1, 3, figsize=(15, 5.5))
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.16, top=0.88, wspace=0.25)
    groups = ("nmae_percent", "error_at_peak_percent")
    for ax, q in zip(axs, KINETIC_QUANTITIES, strict=True):
        sub = kdf[kdf["quantity"] == q]
        _grouped_boxes(ax, groups, acts, lambda g, a, sub=sub: sub.loc[
            sub["activity"] == a, g], hatch_second=("error_at_peak_percent",))
        ax.set_xticklabels(["nMAE", "error at peak"])
        ax.set_ylim(bottom=0)
        ax.set_title(_title(q), fontsize=11)
        ax.set_ylabel("normalised error (%)")
    _activity_legend(fig, acts)
    fig.suptitle("Kinetics: normalised MAE (filled) and error at peak (hatched)", fontsize=12)
    return _save(fig, path)


def _kinetics_span_boxplots(kdf: pd.DataFrame, path: Path) -> Path:
    """Fig 8: load span per activity for axial force, bending and torsional moment."""
    plt = _pyplot()
    acts = _activities(kdf)
    fig, axs = plt.subplots(1, 3, figsize=(15, 5.5))
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.16, top=0.88, wspace=0.25)
    for ax, q in zip(axs, KINETIC_QUANTITIES, strict=True):
        sub = kdf[kdf["quantity"] == q]
        _grouped_boxes(ax, ("span",), acts, lambda g, a, sub=sub: sub.loc[
            sub["activity"] == a, g])
        ax.set_xticklabels([""])
        ax.set_ylim(bottom=0)
        ax.set_title(_title(q), fontsize=11)
        ax.set_ylabel(f"span ({KINETIC_UNITS[q]})")
    _activity_legend(fig, acts)
    fig.suptitle("Load span per activity", fontsize=12)
    return _save(fig, path)


def _stats(values: pd.Series) -> dict[str, float]:
    v = pd.to_numeric(values, errors="coerce").dropna()
    if v.empty:
        return {"n": 0, "median": math.nan, "max": math.nan}
    return {"n": int(v.size), "median": float(v.median()), "max": float(v.max())}


def _library_stats(df: pd.DataFrame) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for act in _activities(df):
        a = df[df["activity"] == act]
        out[act] = {
            var: {comp: {**_stats(a.loc[(a["variable"] == var) & (a["axis"] == comp),
                                        "nmae_percent"]),
                         "span_median": _stats(a.loc[(a["variable"] == var)
                                                     & (a["axis"] == comp), "span"])["median"]}
                  for comp in METRICS}
            for var in VARIABLES if (a["variable"] == var).any()}
    return out


def _library_table_html(df: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(_LABELS[c])}</th>" for c in METRICS)
    rows = []
    for act in _activities(df):
        a = df[df["activity"] == act]
        for var in VARIABLES:
            sub = a[a["variable"] == var]
            if sub.empty:
                continue
            goal = float(sub["goal_percent"].iloc[0])
            cells = ""
            for comp in METRICS:
                s = _stats(sub.loc[sub["axis"] == comp, "nmae_percent"])
                cls = ("na" if not math.isfinite(s["median"]) else
                       "ok" if not math.isfinite(goal) or s["median"] <= goal else "bad")
                cells += (f"<td class=\"{cls}\">{_fmt(s['median'])} / {_fmt(s['max'])}</td>")
            verdicts = sub.drop_duplicates("trial")["pass"]
            n_pass = int((verdicts == True).sum())  # noqa: E712 (nullable boolean)
            rows.append(f"<tr><td class=\"name\">{act}</td><td class=\"name\">{_title(var)}"
                        f"</td>{cells}<td>{_fmt(goal, 0)}</td>"
                        f"<td>{n_pass}/{len(verdicts)}</td></tr>")
    return ("<table><tr><th class=\"name\">activity</th><th class=\"name\">variable</th>"
            + head + "<th>goal (%)</th><th>passed</th></tr>\n" + "\n".join(rows)
            + "</table>\n<p class=\"meta\">cells: median / max nMAE (%) across trials; "
            "coloured by the median against the goal.</p>\n")


def _trials_html(trials: Sequence[TrialData], links: Mapping[str, str]) -> str:
    rows = []
    for tr in trials:
        name = html.escape(tr.name)
        if tr.name in links:
            name = f"<a href=\"{html.escape(links[tr.name])}\">{name}</a>"
        verdicts = list(tr.passed.values())
        overall = None if (not verdicts or None in verdicts) else all(verdicts)
        worst = max((tr.nmae[v][c] - tr.goals[v] for v in tr.variables for c in METRICS
                     if math.isfinite(tr.nmae[v][c])), default=math.nan)
        al = tr.verification.get("alignment") if isinstance(
            tr.verification.get("alignment"), dict) else {}
        rows.append(f"<tr><td class=\"name\">{name}</td><td class=\"name\">{tr.activity}</td>"
                    f"{_pass_cell(overall)}<td>{_fmt(worst)}</td>"
                    f"<td>{_fmt(al.get('offset_s'), 4)}</td><td>{_fmt(al.get('rate'), 4)}</td>"
                    f"<td class=\"name\">{'yes' if tr.kinetics_errors else 'no'}</td></tr>")
    return ("<table><tr><th class=\"name\">trial</th><th class=\"name\">activity</th>"
            "<th>verdict</th><th>worst nMAE − goal (points)</th><th>offset (s)</th>"
            "<th>rate</th><th class=\"name\">kinetics</th></tr>\n" + "\n".join(rows)
            + "</table>\n")


def _kinetics_library_html(kdf: pd.DataFrame) -> str:
    rows = []
    for act in _activities(kdf):
        for q in KINETIC_QUANTITIES:
            sub = kdf[(kdf["activity"] == act) & (kdf["quantity"] == q)]
            if sub.empty:
                continue
            m, p, s = (_stats(sub[c]) for c in ("nmae_percent", "error_at_peak_percent", "span"))
            rows.append(f"<tr><td class=\"name\">{act}</td><td class=\"name\">{_title(q)}</td>"
                        f"<td>{_fmt(m['median'])} / {_fmt(m['max'])}</td>"
                        f"<td>{_fmt(p['median'])} / {_fmt(p['max'])}</td>"
                        f"<td>{_fmt(s['median'], 3)} {html.escape(KINETIC_UNITS[q])}</td>"
                        f"<td>{m['n']}</td></tr>")
    return ("<table><tr><th class=\"name\">activity</th><th class=\"name\">load</th>"
            "<th>nMAE (%) median / max</th><th>error at peak (%) median / max</th>"
            "<th>median span</th><th>trials</th></tr>\n" + "\n".join(rows) + "</table>\n")


def library_report(dirs: Sequence[str | Path], out_dir: str | Path, *,
                   names: Sequence[str] | None = None,
                   trial_pages: Mapping[str, str | Path] | None = None) -> Path:
    """Write the report across verification folders ``dirs``; return its ``index.html``.

    Written to ``out_dir``: ``nmae_boxplots.png`` (Fig 5: nMAE per activity, variable and
    axis with the goals), ``span_boxplots.png`` (Fig 6), ``kinetics_boxplots.png`` and
    ``kinetics_span_boxplots.png`` (Figs 7–8) when any trial has ``kinetics.json``,
    ``summary.csv``/``summary.parquet`` (:func:`summary_table`), ``kinetics_summary.csv``,
    ``summary.json`` (per-activity median/max) and a self-contained ``index.html``.
    ``names`` gives the trials' names (default: folder names); ``trial_pages`` maps a trial
    name to its page, linked relatively from the index.
    """
    if not dirs:
        raise InputFormatError("no verification folders given", field="dirs",
                               expected="at least one verification folder")
    if names is not None and len(names) != len(dirs):
        raise InputFormatError(f"{len(names)} names for {len(dirs)} folders", field="names")
    trials = [load_trial(d, name=None if names is None else names[i])
              for i, d in enumerate(dirs)]
    seen: dict[str, int] = {}
    for tr in trials:       # unique names in the tables
        if tr.name in seen:
            seen[tr.name] += 1
            tr.name = f"{tr.name}#{seen[tr.name]}"
        else:
            seen[tr.name] = 1
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputFormatError("exists and is not a folder", path=out, field="--out",
                               expected="a folder for the report")
    out.mkdir(parents=True, exist_ok=True)
    df = summary_table(trials)
    kdf = kinetics_table(trials)
    with atomic_path(out / "summary.parquet") as tmp:
        df.to_parquet(tmp, index=False)
    with atomic_write(out / "summary.csv", encoding="utf-8", newline="") as f:
        df.to_csv(f, index=False)
    figures = [
        (_nmae_boxplots(df, out / "nmae_boxplots.png"),
         "normalised MAE per activity, variable and thorax axis (cf. the study's Fig 5)"),
        (_span_boxplots(df, out / "span_boxplots.png"),
         "span of the desired motion per activity, variable and axis (cf. Fig 6)"),
    ]
    if len(kdf):
        with atomic_write(out / "kinetics_summary.csv", encoding="utf-8", newline="") as f:
            kdf.to_csv(f, index=False)
        figures.append((_kinetics_error_boxplots(kdf, out / "kinetics_boxplots.png"),
                        "kinetic normalised MAE and error at peak per activity (cf. Fig 7)"))
        figures.append((_kinetics_span_boxplots(kdf, out / "kinetics_span_boxplots.png"),
                        "load span per activity (cf. Fig 8)"))
    links: dict[str, str] = {}
    for key, page in (trial_pages or {}).items():
        page = Path(page)
        try:
            links[key] = Path(os.path.relpath(page, out)).as_posix()
        except ValueError:      # another drive on Windows
            links[key] = page.as_posix()
    counts = {a: sum(tr.activity == a for tr in trials) for a in _activities(df)}
    write_json(out / "summary.json", {
        "report": "library",
        "trials": [{"trial": tr.name, "activity": tr.activity,
                    "verification_dir": str(tr.directory), "pass": tr.passed,
                    "report": links.get(tr.name)} for tr in trials],
        "trials_per_activity": counts,
        "nmae_percent": _library_stats(df),
        "kinetics": kdf.drop(columns=["verification_dir"]).to_dict(orient="records"),
        "figures": [p.name for p, _ in figures],
        "report_humrep_lab_version": __version__,
    })
    count_text = ", ".join(f"{a}: {n}" for a, n in counts.items())
    body = [f"<p>{len(trials)} trials ({html.escape(count_text)}).</p>\n",
            "<h2>Normalised MAE per activity and variable</h2>\n", _library_table_html(df),
            "<h2>Kinetics</h2>\n",
            _kinetics_library_html(kdf) if len(kdf)
            else "<p class=\"note\">no trial has kinetics</p>\n",
            "<h2>Figures</h2>\n", *(_figure_html(p, cap) for p, cap in figures),
            "<h2>Trials</h2>\n", _trials_html(trials, links),
            "<p class=\"meta\">machine-readable: summary.csv, summary.parquet (one row per "
            "trial × variable × axis), summary.json"
            + (", kinetics_summary.csv" if len(kdf) else "") + "</p>\n"]
    index = out / "index.html"
    _write_text(index, _page("Verification library report", "".join(body)))
    _write_text(out / MARKER_FILE, "library\n")
    return index
