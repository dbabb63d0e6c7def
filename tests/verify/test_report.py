"""Reports of verified trials (humrep_lab.verify.report, ``humrep report``), on synthetic
verification folders: sines with known amplitudes and a known achieved − desired difference."""

from __future__ import annotations

import argparse
import json
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from humrep_lab import cli
from humrep_lab.errors import InputFormatError
from humrep_lab.verify import report_cli
from humrep_lab.verify.metrics import METRICS
from humrep_lab.verify.report import (
    KINETIC_QUANTITIES,
    find_verification_dirs,
    library_report,
    load_trial,
    trial_report,
)
from humrep_lab.verify.signals import AXES, VARIABLES

RATE = 100.0
DURATION = 2.0
AMPLITUDE = {   # SI units: m, rad, m/s, rad/s, m/s², rad/s²
    "position": 0.10, "orientation": 0.5, "linear_velocity": 0.6,
    "angular_velocity": 3.0, "linear_acceleration": 4.0, "angular_acceleration": 20.0,
}
AXIS_SCALE = {"ML": 1.0, "AP": 0.5, "IS": 0.25}


def nmae_values(base: float) -> dict[str, dict[str, float]]:
    """Distinct, recognisable nMAE numbers: base + 0.1·variable + 0.01·component (2 decimals)."""
    return {var: {c: round(base + 0.1 * i + 0.01 * j, 2) for j, c in enumerate(METRICS)}
            for i, var in enumerate(VARIABLES)}


def make_verification(folder: Path, *, base: float, activity: str | None = None,
                      kinetics: bool = True, fail: tuple[str, ...] = (),
                      variables: tuple[str, ...] = VARIABLES) -> dict[str, Any]:
    """Write a verification folder: signals are sines of 1 Hz, achieved = 0.97·desired (a known
    difference); the window is the whole 2 s, so per-axis spans are 2·amplitude·axis scale.
    ``variables`` limits the variables written (fewer figures: faster tests)."""
    folder.mkdir(parents=True)
    t = np.arange(int(DURATION * RATE) + 1) / RATE
    cols: dict[str, np.ndarray] = {"t": t}
    for var in variables:
        amp = AMPLITUDE[var]
        for ax, scale in AXIS_SCALE.items():
            phase = {"ML": 0.0, "AP": 0.5, "IS": 1.0}[ax]
            d = amp * scale * np.sin(2 * np.pi * t + phase)
            cols[f"desired_{var}_{ax}"] = d
            cols[f"achieved_{var}_{ax}"] = 0.97 * d
    pd.DataFrame(cols).to_parquet(folder / "signals.parquet", index=False)
    nmae = {var: v for var, v in nmae_values(base).items() if var in variables}
    for var in fail:
        nmae[var]["ML"] = 42.0
    data: dict[str, Any] = {
        "desired": f"{folder.name}.smoothFrames.txt", "achieved": f"{folder.name}_ndi.csv",
        "frames": len(t), "window": {"start_s": 0.0, "end_s": DURATION},
        "alignment": {"offset_s": 0.125 + base / 100, "rate": 1.0015, "yaw_deg": 3.5,
                      "translation_m": [0.001, -0.002, 0.0005], "correlation": 0.9987},
        "axes": "thorax", "nmae_percent": nmae,
        "goals_percent": {"pose": 5, "velocity": 10, "acceleration": 15},
        "pass": {var: var not in fail for var in variables},
        "settings": {"filter_hz": 8.0, "order": 4},
        "humrep_lab_version": "9.9.9-test",
    }
    if activity is not None:
        data["activity"] = activity
    (folder / "verification.json").write_text(json.dumps(data), encoding="utf-8")
    if kinetics:
        k = {"t": t}
        for col in ("axial_force_N", "bending_moment_Nm", "torsional_moment_Nm"):
            d = 50 + 40 * np.sin(2 * np.pi * t)
            k[f"desired_{col}"] = d
            k[f"achieved_{col}"] = d * 1.05
        pd.DataFrame(k).to_parquet(folder / "kinetics.parquet", index=False)
        errors = {q: {"nmae_percent": round(base + 1 + i, 2),
                      "error_at_peak_percent": round(base + 2.5 + i, 2), "span": 80.0 + i}
                  for i, q in enumerate(KINETIC_QUANTITIES)}
        (folder / "kinetics.json").write_text(json.dumps({"errors": errors}), encoding="utf-8")
    return data


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """3 trials, 2 activities: JJ (name), JJ (key, no kinetics, orientation fails), JL."""
    root = tmp_path_factory.mktemp("verifications")
    inputs = {
        "s01__UEK_015_JJ_free_01": make_verification(root / "s01" / "UEK_015_JJ_free_01",
                                                     base=1.0),
        "s01__trial_b": make_verification(root / "s01" / "trial_b", base=2.0, activity="JJ",
                                          kinetics=False, fail=("orientation",)),
        "s02__UEK_015_JL_02": make_verification(root / "s02" / "UEK_015_JL_02", base=3.0),
    }
    out = root / "out"
    index, n = report_cli.run_report(root, out)
    return {"root": root, "out": out, "index": index, "n": n, "inputs": inputs}


class _Collector(HTMLParser):
    """Table cells (text, class) and every src/href of an HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: list[tuple[str, str]] = []
        self.refs: list[str] = []
        self._cell: list[str] | None = None
        self._cls = ""

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        for key in ("src", "href"):
            if a.get(key) is not None:
                self.refs.append(a[key] or "")
        if tag in ("td", "th"):
            self._cell, self._cls = [], a.get("class") or ""

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.cells.append(("".join(self._cell).strip(), self._cls))
            self._cell = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def parse(path: Path) -> _Collector:
    c = _Collector()
    c.feed(path.read_text(encoding="utf-8"))
    return c


def assert_png(path: Path) -> None:
    assert path.is_file(), path
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.width >= 800 and im.height >= 400


# -- trial reports ------------------------------------------------------------------------------
def test_trial_reports_exist_with_valid_pngs(library: dict[str, Any]) -> None:
    assert library["n"] == 3
    for name in library["inputs"]:
        out = library["out"] / "trials" / name
        assert (out / "index.html").is_file()
        for var in VARIABLES:
            assert_png(out / f"{var}.png")
        assert (out / "verification.json").is_file()
        assert (out / "summary.json").is_file()
    assert_png(library["out"] / "trials" / "s01__UEK_015_JJ_free_01" / "kinetics.png")


def test_trial_html_has_the_table_values_and_is_self_contained(library: dict[str, Any]) -> None:
    for name, data in library["inputs"].items():
        page = library["out"] / "trials" / name / "index.html"
        c = parse(page)
        texts = [t for t, _ in c.cells]
        for var in VARIABLES:
            for comp in METRICS:
                assert f"{data['nmae_percent'][var][comp]:.2f}" in texts, (name, var, comp)
        assert f"{data['alignment']['offset_s']:.4f}" in texts
        assert f"{data['alignment']['rate']:.4f}" in texts
        assert c.refs and all(r.startswith(("data:image/png;base64,", "#")) for r in c.refs)
        text = page.read_text(encoding="utf-8")
        assert not re.search(r"https?://|<link\b|<script\b|url\(", text)
        assert "9.9.9-test" in text and "filter_hz" in text       # version and settings


def test_pass_fail_is_coloured(library: dict[str, Any]) -> None:
    cells = parse(library["out"] / "trials" / "s01__trial_b" / "index.html").cells
    assert ("FAIL", "fail") in cells
    assert ("42.00", "bad") in cells
    assert sum(1 for c in cells if c == ("PASS", "pass")) == 5
    ok = parse(library["out"] / "trials" / "s02__UEK_015_JL_02" / "index.html").cells
    assert ("FAIL", "fail") not in ok and ("3.00", "ok") in ok


def test_summary_json_equals_input(library: dict[str, Any]) -> None:
    for name, data in library["inputs"].items():
        s = json.loads((library["out"] / "trials" / name / "summary.json").read_text())
        assert s["nmae_percent"] == data["nmae_percent"]
        assert s["pass"] == data["pass"]
        assert s["alignment"] == data["alignment"]
        assert s["goals_percent"] == data["goals_percent"]
        copy = json.loads((library["out"] / "trials" / name / "verification.json").read_text())
        assert copy == data
        for var, amp in AMPLITUDE.items():      # spans of the sines: 2·amplitude·scale (SI)
            for ax in AXES:
                assert s["span_si"][var][ax] == pytest.approx(2 * amp * AXIS_SCALE[ax],
                                                              rel=2e-3)
        assert s["span_display"]["position"]["ML"] == pytest.approx(200.0, rel=2e-3)  # mm


def test_activity_from_key_then_name(library: dict[str, Any]) -> None:
    acts = {n: json.loads((library["out"] / "trials" / n / "summary.json").read_text())
            ["activity"] for n in library["inputs"]}
    assert acts == {"s01__UEK_015_JJ_free_01": "JJ", "s01__trial_b": "JJ",
                    "s02__UEK_015_JL_02": "JL"}


def test_missing_kinetics_is_noted(library: dict[str, Any]) -> None:
    out = library["out"] / "trials" / "s01__trial_b"
    assert not (out / "kinetics.png").exists() and not (out / "kinetics.json").exists()
    assert "no kinetics for this trial" in (out / "index.html").read_text(encoding="utf-8")
    assert json.loads((out / "summary.json").read_text())["kinetics_errors"] is None
    with_k = parse(library["out"] / "trials" / "s01__UEK_015_JJ_free_01" / "index.html")
    texts = [t for t, _ in with_k.cells]
    assert "2.00" in texts and "3.50" in texts    # axial force nMAE, error at peak


def test_trial_report_default_out_and_no_signals(tmp_path: Path) -> None:
    d = tmp_path / "JO_03"
    make_verification(d, base=1.5, kinetics=False)
    (d / "signals.parquet").unlink()
    index = trial_report(d)
    assert index == d / "report" / "index.html"
    assert not list(index.parent.glob("*.png"))
    text = index.read_text(encoding="utf-8")
    assert "no signals.parquet" in text and "1.50" in text
    # the report folder (with its copy of verification.json) is not a new trial
    assert find_verification_dirs(tmp_path) == [d]


# -- library report -----------------------------------------------------------------------------
def test_library_boxplots_and_summary_rows(library: dict[str, Any]) -> None:
    out = library["out"]
    for png in ("nmae_boxplots", "span_boxplots", "kinetics_boxplots",
                "kinetics_span_boxplots"):
        assert_png(out / f"{png}.png")
    csv = pd.read_csv(out / "summary.csv")
    assert len(csv) == 3 * len(VARIABLES) * len(METRICS)
    assert not csv.duplicated(["trial", "variable", "axis"]).any()
    pq = pd.read_parquet(out / "summary.parquet")
    assert len(pq) == len(csv)
    for name, data in library["inputs"].items():
        for var in VARIABLES:
            for comp in METRICS:
                row = csv[(csv["trial"] == name) & (csv["variable"] == var)
                          & (csv["axis"] == comp)]
                assert row["nmae_percent"].item() == data["nmae_percent"][var][comp]
    assert set(csv["activity"]) == {"JJ", "JL"}
    pos = csv[(csv["variable"] == "position") & (csv["axis"] == "ML")]
    assert pos["span"].to_numpy() == pytest.approx(200.0, rel=2e-3)
    assert set(pos["span_unit"]) == {"mm"}
    kin = pd.read_csv(out / "kinetics_summary.csv")
    assert len(kin) == 2 * len(KINETIC_QUANTITIES)


def test_library_html(library: dict[str, Any]) -> None:
    page = library["index"]
    assert page == library["out"] / "index.html"
    c = parse(page)
    imgs = [r for r in c.refs if r.startswith("data:image/png;base64,")]
    assert len(imgs) == 4
    links = [r for r in c.refs if not r.startswith("data:")]
    assert sorted(links) == sorted(f"trials/{n}/index.html" for n in library["inputs"])
    assert all((page.parent / r).is_file() for r in links)
    assert not re.search(r"https?://|<link\b|<script\b", page.read_text(encoding="utf-8"))
    texts = [t for t, _ in c.cells]
    assert "1.50 / 2.00" in texts   # JJ position ML: median / max over nMAE 1.00 and 2.00
    s = json.loads((library["out"] / "summary.json").read_text())
    assert s["trials_per_activity"] == {"JJ": 2, "JL": 1}


def test_library_without_any_kinetics(tmp_path: Path) -> None:
    dirs = [tmp_path / "a_JO", tmp_path / "b_IR"]
    for i, d in enumerate(dirs):
        make_verification(d, base=1.0 + i, kinetics=False, variables=VARIABLES[:3])
    index = library_report(dirs, tmp_path / "lib")
    assert_png(tmp_path / "lib" / "nmae_boxplots.png")
    assert not (tmp_path / "lib" / "kinetics_boxplots.png").exists()
    assert not (tmp_path / "lib" / "kinetics_summary.csv").exists()
    assert "no trial has kinetics" in index.read_text(encoding="utf-8")
    assert len(pd.read_csv(tmp_path / "lib" / "summary.csv")) == 2 * 3 * 5


# -- bad input ----------------------------------------------------------------------------------
def test_no_verification_anywhere(tmp_path: Path) -> None:
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    with pytest.raises(InputFormatError, match=r"no verification\.json found"):
        report_cli.run_report(tmp_path / "empty", tmp_path / "out")
    with pytest.raises(InputFormatError, match="does not exist"):
        find_verification_dirs(tmp_path / "missing")
    with pytest.raises(InputFormatError, match=r"no verification\.json in"):
        trial_report(tmp_path / "empty")
    with pytest.raises(InputFormatError, match="no verification folders"):
        library_report([], tmp_path / "out")


def test_malformed_json(tmp_path: Path) -> None:
    d = tmp_path / "JJ_bad"
    make_verification(d, base=1.0, kinetics=False)
    (d / "verification.json").write_text('{"nmae_percent": {\n  "position": [1,\n', "utf-8")
    with pytest.raises(InputFormatError, match=r"verification\.json:\d+: malformed JSON"):
        load_trial(d)


@pytest.mark.parametrize(("patch", "message"), [
    ({"nmae_percent": None}, "field nmae_percent: is a JSON NoneType"),
    ({"nmae_percent": {"speed": {}}}, "field nmae_percent: no known variable"),
    ({"nmae_percent": {"position": {"ML": "3%"}}}, "field nmae_percent.position.ML: '3%'"),
    ({"pass": {"position": "yes"}}, "field pass.position: 'yes' is not a boolean"),
    ({"activity": "swimming"}, "field activity: unknown activity"),
])
def test_bad_fields(tmp_path: Path, patch: dict[str, Any], message: str) -> None:
    d = tmp_path / "JJ_01"
    data = make_verification(d, base=1.0, kinetics=False)
    data.update(patch)
    (d / "verification.json").write_text(json.dumps(data), "utf-8")
    with pytest.raises(InputFormatError, match=re.escape(message)):
        load_trial(d)
    missing = {k: v for k, v in data.items() if k != "nmae_percent"}
    (d / "verification.json").write_text(json.dumps(missing), "utf-8")
    with pytest.raises(InputFormatError, match="field nmae_percent: missing"):
        load_trial(d)


def test_json_list_and_bad_parquet(tmp_path: Path) -> None:
    d = tmp_path / "JJ_01"
    make_verification(d, base=1.0, kinetics=False)
    (d / "signals.parquet").write_bytes(b"not parquet")
    with pytest.raises(InputFormatError, match=r"signals\.parquet: cannot read Parquet"):
        load_trial(d)
    (d / "verification.json").write_text("[1, 2]", "utf-8")
    with pytest.raises(InputFormatError, match="top level is a JSON list"):
        load_trial(d)


# -- command line -------------------------------------------------------------------------------
def _parser(command: str | None = None) -> argparse.ArgumentParser:
    parser = cli._Parser(prog="humrep")
    sub = parser.add_subparsers(dest="command", parser_class=cli._Parser)
    report_cli.register(sub)
    return parser


def test_cli_single_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(cli, "build_parser", _parser)
    d = tmp_path / "UEK_001_IR90_01"
    make_verification(d, base=1.0, kinetics=False, variables=("position", "angular_velocity"))
    assert cli.main(["report", str(d)]) == 0
    out = capsys.readouterr().out
    assert "wrote report" in out and str(d / "report" / "index.html") in out
    assert (d / "report" / "trials" / "UEK_001_IR90_01" / "index.html").is_file()
    assert len(pd.read_csv(d / "report" / "summary.csv")) == 2 * 5
    assert find_verification_dirs(d) == [d]        # a second run would not re-read the report


def test_out_inside_or_equal_to_the_input(tmp_path: Path) -> None:
    make_verification(tmp_path / "v" / "JJ_01", base=1.0, kinetics=False, variables=("position",))
    index, n = report_cli.run_report(tmp_path / "v", tmp_path / "v")
    assert n == 1 and index == tmp_path / "v" / "index.html"
    assert (tmp_path / "v" / "trials" / "JJ_01" / "verification.json").is_file()
    assert find_verification_dirs(tmp_path / "v") == [tmp_path / "v" / "JJ_01"]


def test_cli_bad_input_is_one_line_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(cli, "build_parser", _parser)
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no verification.json found" in err
    (tmp_path / "file").write_text("x")
    make_verification(tmp_path / "JJ", base=1.0, kinetics=False, variables=("position",))
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "file")]) == 2
    assert "is not a folder" in capsys.readouterr().err

