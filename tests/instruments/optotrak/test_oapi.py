"""The OAPI binding: struct layouts, prototypes, marshalling, error text and timeouts."""

from __future__ import annotations

import ctypes as C
import struct
import sys

import numpy as np
import pytest

from instruments.optotrak import oapi
from instruments.optotrak.errors import OapiError, OapiTimeout
from tests.fakes.oapi import FakeOapi, static_markers_mm


def test_struct_sizes_follow_the_platform_long():
    assert C.sizeof(oapi.Position3d) == 12
    assert C.sizeof(oapi.QuatTransformation) == 28
    assert C.sizeof(oapi.RotationTransformation) == 48
    assert C.sizeof(oapi.TransformationUnion) == 48
    long_size = C.sizeof(C.c_long)
    # two longs, two floats, the 48-byte union, padded to the alignment of long
    raw = 2 * long_size + 8 + 48
    assert C.sizeof(oapi.OptotrakRigid) == -(-raw // long_size) * long_size
    assert oapi.RIGID_DTYPE.itemsize == C.sizeof(oapi.OptotrakRigid)
    assert oapi.OptotrakRigid.QuaternionError.offset == 2 * long_size


@pytest.mark.skipif(not (sys.platform.startswith("linux") and C.sizeof(C.c_void_p) == 8),
                    reason="LP64 Linux layout")
def test_rigid_record_is_72_bytes_on_lp64_linux():
    assert C.sizeof(oapi.OptotrakRigid) == 72   # 64 on Windows, where long is 4 bytes


def test_bad_float_is_the_ee_pattern():
    assert struct.pack("<f", oapi.BAD_FLOAT) == b"\xee\xee\xee\xee"
    assert oapi.BAD_FLOAT < oapi.MAX_NEGATIVE


def test_rigid_dtype_reads_what_ctypes_wrote():
    rec = (oapi.OptotrakRigid * 2)()
    rec[1].RigidId, rec[1].flags, rec[1].QuaternionError = 7, 1, 0.25
    q = rec[1].transformation.quaternion
    q.rotation.q0, q.rotation.qz, q.translation.y = 0.5, -0.5, 123.5
    view = np.frombuffer(rec, dtype=oapi.RIGID_DTYPE)
    assert view[1]["RigidId"] == 7 and view[1]["flags"] == 1
    assert view[1]["QuaternionError"] == np.float32(0.25)
    assert view[1]["q"].tolist() == [0.5, 0.0, 0.0, -0.5]
    assert view[1]["t"].tolist() == [0.0, 123.5, 0.0]


def test_missing_library_file_is_reported(tmp_path):
    with pytest.raises(OapiError, match="no such file"):
        oapi.load_library(tmp_path / "liboapi.so")


def test_a_library_without_the_oapi_names_them():
    with pytest.raises(OapiError, match="missing TransputerDetermineSystemCfg"):
        oapi.declare_prototypes(C.CDLL(None), where="libc")


@pytest.fixture
def up():
    f = FakeOapi(static_markers_mm(5))
    b = oapi.Oapi(f.table, timeout_s=1.0)
    yield f, b
    f.release()
    b.close()


def test_arguments_arrive_as_the_device_sees_them(up):
    f, b = up
    b.load_system("system")
    b.initialize_system(oapi.OPTO_LOG_ERRORS_FLAG)
    b.setup_collection(5, 123.4, 2500.0, 30, 160, 0, 0.35, 7.0, 99999.0, 0.0, 0x40)
    assert f.calls[-1] == ("OptotrakSetupCollection",
                           (5, pytest.approx(123.4, rel=1e-7), 2500.0, 30, 160, 0,
                            pytest.approx(0.35, rel=1e-7), 7.0, 99999.0, 0.0, 0x40))
    xyz = np.array([[1.5, 2.25, -3.0], [4.0, 5.0, 6.125], [0.0, 1.0, 0.5]])
    normals = np.eye(3)
    b.rigid_body_add(3, 2, xyz, normals, 0x1040)
    name, args = f.calls[-1]
    assert name == "RigidBodyAdd" and args[:3] == (3, 2, 3) and args[5] == 0x1040
    np.testing.assert_array_equal(args[3], xyz)
    np.testing.assert_array_equal(args[4], normals)
    st = b.get_status()
    assert st["markers"] == 5 and st["frame_hz"] == pytest.approx(123.4, rel=1e-7)
    assert st["rigid_bodies"] == 1 and st["flags"] & oapi.OPTOTRAK_CERTUS_FLAG


def test_errors_carry_the_oapi_text(up):
    f, b = up
    f.fail["TransputerLoadSystem"] = (1003, "Unable to open system file system.nif")
    with pytest.raises(OapiError) as err:
        b.load_system("system")
    assert err.value.code == 1003
    assert "Unable to open system file system.nif" in str(err.value)
    assert "loading the system file 'system'" in str(err.value)
    assert f.names()[-1] == "OptotrakGetErrorString"


def test_a_state_error_from_the_device(up):
    _, b = up
    with pytest.raises(OapiError, match="system not loaded"):
        b.load_camera_parameters("standard")


def test_data_marshalling_bad_float_and_frame(up):
    f, b = up
    b.load_system("system")
    b.initialize_system(1)
    b.load_camera_parameters("standard")
    b.setup_collection(5, 100.0, 2500.0, 30, 160, 0, 0.35, 7.0, 99999.0, 0.0, 0x40)
    b.activate_markers()
    f.advance(41)
    f.missing[41] = {3}
    f.frame_flags[41] = oapi.OPTO_BUFFER_OVERRUN_FLAG
    fr = b.data_get_latest_3d(5)
    assert (fr.frame_number, fr.n_elements, fr.flags) == (41, 5, 1)
    assert fr.positions_mm.dtype == np.float32
    assert (fr.positions_mm[3] == oapi.BAD_FLOAT).all()
    np.testing.assert_array_equal(np.delete(fr.positions_mm, 3, 0),
                                  np.delete(static_markers_mm(5), 3, 0).astype(np.float32))


@pytest.mark.timeout(30)
def test_a_hanging_call_times_out_and_blocks_later_calls(up):
    f, b = up
    f.hang.add("TransputerInitializeSystem")
    b.load_system("system")
    with pytest.raises(OapiTimeout, match=r"did not return within 0\.2 s"):
        b.initialize_system(1, timeout_s=0.2)
    assert b.stuck_in == "TransputerInitializeSystem"
    with pytest.raises(OapiTimeout, match="still blocked in TransputerInitializeSystem"):
        b.load_camera_parameters("standard")
