"""ASF/AMC reader: real CMU/HDM05 takes, known answers, malformed input (fuzzed)."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import rot_x, rot_y, rot_z
from humrep_lab.motion.formats import asf_amc
from humrep_lab.motion.formats.asf_amc import (
    euler_matrix,
    find_asf,
    forward_kinematics,
    parse_amc,
    parse_asf,
    read_amc_skeleton,
    read_amc_trajectory,
    skeleton_trajectory,
)
from humrep_lab.motion.trajectory import Trajectory
from tests.tolerances import CLOSED_FORM


def elevation_deg(traj: Trajectory) -> np.ndarray:
    """Angle between the shaft pointing distally (-z humerus) and -y of the ISB thorax."""
    down = -traj.T_lab_thorax[:, :3, 1]
    c = np.einsum("ni,ni->n", -traj.T_lab_humerus[:, :3, 2], down)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


@pytest.fixture(scope="module")
def jacks(cmu_jj):
    return read_amc_skeleton(cmu_jj / "14_14.amc"), None


@pytest.fixture(scope="module")
def run(realdata):
    return read_amc_skeleton(realdata / "cmu-run" / "09_06-run.amc")


def test_jumping_jacks_peak_elevation(jacks):
    sm, _ = jacks
    traj = skeleton_trajectory(sm, side="right")
    assert len(traj) == 4653 and traj.rate == pytest.approx(120.0)
    elev = elevation_deg(traj)[traj.times <= 3.8]
    assert 110.0 <= elev.max() <= 130.0  # measured 127.6 deg
    assert elev.min() < 10.0
    left = elevation_deg(skeleton_trajectory(sm, side="left"))[traj.times <= 3.8]
    assert 100.0 <= left.max() <= 135.0
    # (its read time is benchmarks/bench_motion.py's read_amc_skeleton_cmu_14_14, not a test)


def test_jacks_trajectory_metadata(jacks):
    traj = skeleton_trajectory(jacks[0], side="right", trial="14_14")
    assert traj.humerus_length == pytest.approx(5.33589 * 0.0254 / 0.45)
    assert traj.side == "right" and traj.subject == "14"
    R = traj.T_lab_humerus[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-9)
    # the elbow (humerus bone end) lies at -length along the humerus z axis
    elbow = traj.T_lab_humerus[:, :3, 3] - traj.humerus_length * traj.T_lab_humerus[:, :3, 2]
    np.testing.assert_allclose(elbow, jacks[0].end["rhumerus"], atol=1e-9)
    # z-up lab: the head is above the pelvis
    assert np.all(jacks[0].end["head"][:, 2] > jacks[0].root_position[:, 2] + 0.3)


def test_forearm_flexes_toward_humerus_y(jacks):
    sm = jacks[0]
    for side, pre in (("right", "r"), ("left", "l")):
        T = sm.T_lab_humerus(side)
        fore = sm.end[pre + "radius"] - sm.start[pre + "radius"]
        local = np.einsum("nji,nj->ni", T[:, :3, :3], fore)
        assert np.all(local[:, 1] > -1e-9)  # never behind: flexion >= 0 moves it anterior
        np.testing.assert_allclose(local[:, 0], 0.0, atol=1e-9)  # hinge along humerus x


def test_run_root_speed_and_elevation(run):
    traj = skeleton_trajectory(run, side="right")
    p = run.root_position
    speed = np.linalg.norm(p[-1, :2] - p[0, :2]) / traj.duration
    assert speed == pytest.approx(3.6, abs=0.3)  # measured 3.64 m/s
    assert np.ptp(p[:, 2]) < 0.2  # running on level ground, z up
    elev = elevation_deg(traj)
    assert 5.0 < elev.min() < 12.0 and 34.0 < elev.max() < 42.0  # measured 7.8-38.3 deg


def test_read_amc_trajectory_finds_skeleton(realdata):
    traj = read_amc_trajectory(realdata / "hdm05-jog-c3d" / "HDM_dg_06-03_03_120.amc",
                               side="left")
    assert traj.subject == "HDM_dg" and traj.side == "left" and len(traj) == 202
    assert traj.rate == pytest.approx(120.0)


def test_find_asf_naming_rules(tmp_path):
    for name in ("14.asf", "13.asf", "09-run.asf", "HDM_dg.asf", "HDM_bk.asf"):
        (tmp_path / name).write_text("")
    assert find_asf(tmp_path / "14_14.amc").name == "14.asf"
    assert find_asf(tmp_path / "09_06-run.amc").name == "09-run.asf"
    assert find_asf(tmp_path / "HDM_dg_06-03_03_120.amc").name == "HDM_dg.asf"
    with pytest.raises(InputFormatError, match="cannot tell"):
        find_asf(tmp_path / "walk.amc")
    solo = tmp_path / "solo"
    solo.mkdir()
    (solo / "x.asf").write_text("")
    assert find_asf(solo / "walk.amc").name == "x.asf"


def test_euler_convention_first_axis_first():
    a, b, c = 0.3, -0.7, 1.1
    np.testing.assert_allclose(euler_matrix(np.array([a, b, c]), "xyz"),
                               rot_z(c) @ rot_y(b) @ rot_x(a), atol=CLOSED_FORM)
    np.testing.assert_allclose(euler_matrix(np.array([c, b, a]), "zyx"),
                               rot_x(a) @ rot_y(b) @ rot_z(c), atol=CLOSED_FORM)


@pytest.fixture(scope="module")
def asf_text(cmu_jj) -> str:
    return (cmu_jj / "14.asf").read_text()


def _zero_amc(skel, n=2, root=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)) -> str:
    lines = [":FULLY-SPECIFIED", ":DEGREES"]
    for f in range(1, n + 1):
        lines.append(str(f))
        lines.append("root " + " ".join(str(v) for v in root))
        lines += [f"{b.name} " + " ".join(["0"] * len(b.dofs))
                  for b in skel.bones.values() if b.dofs]
    return "\n".join(lines) + "\n"


def test_rest_pose_known_answer(asf_text):
    skel = parse_asf(asf_text)
    sm = forward_kinematics(skel, parse_amc(_zero_amc(skel), skel))
    traj = skeleton_trajectory(sm)
    L = 5.33589 * 0.0254 / 0.45
    # rest pose: right arm horizontal to the subject's right (lab -y), z up, facing lab +x
    np.testing.assert_allclose(sm.end["rhumerus"] - sm.start["rhumerus"],
                               np.tile([0, -L, 0], (2, 1)), atol=1e-9)
    np.testing.assert_allclose(traj.T_lab_humerus[0, :3, 2], [0, 1, 0], atol=1e-9)
    np.testing.assert_allclose(traj.T_lab_thorax[0, :3, :3],
                               [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    # a root translation of 10 file units is 10 * 0.0254 / 0.45 m, ASF y -> lab z
    sm2 = forward_kinematics(skel, parse_amc(_zero_amc(skel, root=(0, 10, 0, 0, 0, 0)), skel))
    np.testing.assert_allclose(sm2.root_position[0], [0, 0, 10 * 0.0254 / 0.45], atol=1e-12)


def _err(fn, *args, **kw) -> InputFormatError:
    with pytest.raises(InputFormatError) as ei:
        fn(*args, **kw)
    return ei.value


def test_malformed_amc_names_line_and_field(asf_text):
    skel = parse_asf(asf_text)
    good = _zero_amc(skel).splitlines()
    k = next(i for i, s in enumerate(good) if s.startswith("rhumerus"))
    cases = {
        "count": ([*good[:k], "rhumerus 0 0", *good[k + 1:]], "rhumerus", "3 values"),
        "number": ([*good[:k], "rhumerus 0 x 0", *good[k + 1:]], "rhumerus", "finite"),
        "nan": ([*good[:k], "rhumerus 0 nan 0", *good[k + 1:]], "rhumerus", "finite"),
        "unknown": ([*good[:k], "rhumerusX 0 0 0", *good[k + 1:]], "rhumerusX", "ASF"),
        "twice": ([*good[:k], good[k], good[k], *good[k + 1:]], "rhumerus", "one line"),
    }
    for lines, fld, exp in cases.values():
        e = _err(parse_amc, "\n".join(lines), skel, path="x.amc")
        assert e.field == fld and e.path == "x.amc" and exp in str(e)
        assert e.line == k + 1 or e.line == 3  # the bad line, or the frame header
    e = _err(parse_amc, "\n".join(good).replace("\n2\n", "\n5\n"), skel)
    assert e.field == "frame"
    e = _err(parse_amc, ":DEGREES\n", skel)
    assert e.field == "frames"


def test_malformed_asf_names_line_and_field(asf_text):
    e = _err(parse_asf, asf_text.replace("length 5.33589", "length five"), path="s.asf")
    assert e.field == "length" and e.line is not None and e.path == "s.asf"
    assert "length five" not in asf_text and asf_text.splitlines()[e.line - 1].strip() \
        .startswith("length 5.33589")
    e = _err(parse_asf, asf_text.replace("rclavicle rhumerus", "rclavicle rhumerusX"))
    assert e.field == "hierarchy"
    e = _err(parse_asf, asf_text.replace("dof rx ry rz", "dof rx rq rz", 1))
    assert e.field == "dof"
    e = _err(parse_asf, asf_text.replace("axis 180 30 90   XYZ", "axis 180 30 90 XYQ"))
    assert e.field == "axis"


def test_missing_file_is_input_format_error(tmp_path):
    e = _err(read_amc_trajectory, tmp_path / "nope.amc", asf_path=tmp_path / "nope.asf")
    assert "cannot read" in str(e)


# ---------------------------------------------------------------------------- fuzzing
_NOISE = st.sampled_from(["", " ", "\n", "x", "-", "1e999", "nan", "begin", "end", ":units",
                          ":bonedata", "dof rx", "root", "rhumerus", "1", "0.5", "#", "(",
                          "axis", "XYZ", "\t", ":hierarchy", "length -3", "direction 0 0 0"])


@st.composite
def _mutated(draw, text: str) -> str:
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        if not lines:
            break
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["delete", "insert", "replace", "dup", "cut"]))
        tok = draw(_NOISE)
        if op == "delete":
            del lines[i]
        elif op == "insert":
            lines.insert(i, tok)
        elif op == "dup":
            lines.insert(i, lines[i])
        elif op == "cut":
            j = draw(st.integers(0, len(lines[i])))
            lines[i] = lines[i][:j] + tok
        else:
            words = lines[i].split()
            if words:
                words[draw(st.integers(0, len(words) - 1))] = tok
            lines[i] = " ".join(words)
    return "\n".join(lines)


def _full_chain(asf: str, amc: str) -> None:
    skel = parse_asf(asf)
    sm = forward_kinematics(skel, parse_amc(amc, skel))
    for side in ("right", "left"):
        skeleton_trajectory(sm, side=side)


@pytest.fixture(scope="module")
def amc_snippet(cmu_jj) -> str:
    text = (cmu_jj / "14_14.amc").read_text()
    lines = text.splitlines()
    return "\n".join(lines[: 3 + 3 * 30])  # header + 3 frames


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_amc_only_input_format_error(asf_text, amc_snippet, data):
    amc = data.draw(_mutated(amc_snippet))
    with contextlib.suppress(InputFormatError):
        _full_chain(asf_text, amc)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_asf_only_input_format_error(asf_text, amc_snippet, data):
    asf = data.draw(_mutated(asf_text))
    with contextlib.suppress(InputFormatError):
        _full_chain(asf, amc_snippet)


def test_module_constants():
    assert np.isclose(np.linalg.det(asf_amc.P_LAB_ASF), 1.0)
    assert np.isclose(0.0254 / 0.45, 0.056444, atol=1e-6)
