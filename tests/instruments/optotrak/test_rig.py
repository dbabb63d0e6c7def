""".rig files: exact round trip, the published layout, fuzzed reader; bodies from a capture."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from humrep_lab.errors import InputFormatError
from instruments.optotrak.rig import (
    RigFile,
    define_from_capture,
    format_rig,
    parse_rig,
    read_rig,
    write_rig,
)
from instruments.optotrak.sim import hemisphere_body

NDI_STYLE = """         Marker Description File

Real 3D
4       ;Number of markers
1       ;Number of different views
Front
Marker       X          Y         Z      Views
1   -12.5498  -36.1208  78.2332   1
2    10.0000    0.0000   0.0000   1
3     0.0000   20.0000   0.0000   1
4     5.0000    5.0000   9.5000   1

Normals

Marker       X          Y         Z
   0.0000  0.0000  1.0000
   0.0000  0.0000  1.0000
3  0.0000  1.0000  0.0000
   1.0000  0.0000  0.0000
MaxSensorError
0.20
Max3dError         0.50
MarkerAngle
60
"""


def test_reads_the_published_layout(tmp_path):
    path = tmp_path / "cube.rig"
    path.write_text(NDI_STYLE)
    rig = read_rig(path)
    assert rig.markers_mm.shape == (4, 3)
    assert rig.markers_mm[0].tolist() == [-12.5498, -36.1208, 78.2332]
    assert rig.views == ((1,),) * 4 and rig.view_names == ("Front",)
    assert rig.normals[2].tolist() == [0.0, 1.0, 0.0]
    assert rig.parameters == {"MaxSensorError": 0.2, "Max3dError": 0.5, "MarkerAngle": 60.0}
    body = rig.definition("cube", first_marker=7)
    np.testing.assert_array_equal(body.markers_body_m, rig.markers_mm * 1e-3)
    assert body.first_marker == 7


finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(k=st.integers(1, 12), data=st.data())
def test_round_trip_is_exact(tmp_path_factory, k, data):
    xyz = np.array(data.draw(st.lists(st.tuples(finite, finite, finite), min_size=k,
                                      max_size=k)))
    normals = None
    if data.draw(st.booleans()):
        normals = np.array(data.draw(st.lists(st.tuples(finite, finite, finite), min_size=k,
                                              max_size=k)))
    params = data.draw(st.dictionaries(st.sampled_from(["MaxSensorError", "Max3dError",
                                                        "MarkerAngle", "3dRmsError"]), finite))
    rig = RigFile(xyz, tuple((1,) for _ in range(k)), ("Front",), normals, params)
    path = tmp_path_factory.mktemp("rig") / "b.rig"
    write_rig(path, rig)
    back = read_rig(path)
    np.testing.assert_array_equal(back.markers_mm, xyz)
    assert (back.normals is None) == (normals is None)
    if normals is not None:
        np.testing.assert_array_equal(back.normals, normals)
    assert back.parameters == params
    assert format_rig(back) == path.read_text()


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=400))
def test_reader_fuzz_random_text(text):
    with contextlib.suppress(InputFormatError):
        parse_rig(text)


@settings(max_examples=300, deadline=None)
@given(cut=st.integers(0, len(NDI_STYLE)), junk=st.text(max_size=8), pos=st.integers(0, 600))
def test_reader_fuzz_damaged_files(cut, junk, pos):
    text = NDI_STYLE[:cut]
    text = text[:pos] + junk + text[pos:]
    try:
        rig = parse_rig(text)
    except InputFormatError as exc:
        assert "<rig>" in str(exc)
    else:
        assert np.isfinite(rig.markers_mm).all()


def test_errors_name_line_and_field():
    bad = NDI_STYLE.replace("2    10.0000", "2    ten")
    with pytest.raises(InputFormatError, match=r"<rig>:9: field marker 2"):
        parse_rig(bad)


def test_body_from_a_static_capture(rng):
    hs = hemisphere_body()
    R = Rotation.from_rotvec([0.4, -1.0, 0.2]).as_matrix()
    p = np.array([0.2, 0.1, -2.3])
    X = hs.markers_m @ R.T + p
    sigma = 0.1e-3 / np.sqrt(3)
    frames = X + rng.normal(0, sigma, (400, *X.shape))
    frames[5, 2] = np.nan                         # a dropped frame is left out
    cap = define_from_capture(frames, "hs", first_marker=0, normals_OT=hs.normals @ R.T)
    assert cap.n_frames == 399
    # the spread is the noise's 3D RMS (0.1 mm) per marker
    np.testing.assert_allclose(cap.spread_m, 0.1e-3, rtol=0.15)
    # the new definition reproduces the capture: body markers through T_OT_body
    back = cap.body.markers_body_m @ cap.T_OT_body[:3, :3].T + cap.T_OT_body[:3, 3]
    # mean of 399 frames: per-axis error σ/√399 ≈ 3e-6 m; allow 6σ in 3D
    np.testing.assert_allclose(back, X, atol=6 * sigma / np.sqrt(399) * np.sqrt(3))
    # distances between markers (frame-free) match the true body
    d_true = np.linalg.norm(hs.markers_m[:, None] - hs.markers_m[None], axis=-1)
    d_new = np.linalg.norm(cap.body.markers_body_m[:, None] - cap.body.markers_body_m[None],
                           axis=-1)
    np.testing.assert_allclose(d_new, d_true, atol=2e-5)
    # normals come back into the body frame: unit, and at the same angles as the truth
    np.testing.assert_allclose(cap.body.normals_body @ cap.body.normals_body.T,
                               hs.normals @ hs.normals.T, atol=1e-12)
    np.testing.assert_allclose(cap.body.markers_body_m.mean(0), 0, atol=1e-15)


def test_a_moving_capture_is_refused(rng):
    hs = hemisphere_body()
    frames = np.repeat(hs.markers_m[None], 50, axis=0).copy()
    frames[25:, 3] += [0.002, 0, 0]
    with pytest.raises(InputFormatError, match=r"marker 3 moved by 1\.000 mm"):
        define_from_capture(frames, "hs")
