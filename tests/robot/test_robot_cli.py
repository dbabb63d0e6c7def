"""`humrep robot fk|ik`: the JSON contract and one-line errors with exit code 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.cli import main
from humrep_lab.robot import fanuc_to_urdf, fk, m20ia
from instruments.fanuc.units import to_xyzwpr
from tests.tolerances import FK_CHAIN


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_fk_prints_the_pose_in_metres(capsys):
    code, out, err = run(capsys, "robot", "fk", "--joints", "0,0,0,0,0,0")
    assert code == 0 and err == ""
    T = np.array(json.loads(out)["T_base_tool0"])
    np.testing.assert_allclose(T[:3, 3], [1.085, 0.0, 1.04], atol=1e-12)


def test_fk_fanuc_degrees_and_negative_values(capsys):
    code, out, _ = run(capsys, "robot", "fk", "--joints", "-10,30,-30,20,-45,90", "--fanuc",
                       "--deg")
    assert code == 0
    T = np.array(json.loads(out)["T_base_tool0"])
    q = fanuc_to_urdf(np.radians([-10, 30, -30, 20, -45, 90]))
    np.testing.assert_allclose(T, fk(m20ia(), q), atol=FK_CHAIN)


def test_ik_solutions_reproduce_the_pose(capsys):
    q = fanuc_to_urdf(np.radians([15.0, 20.0, -10.0, 30.0, -60.0, 45.0]))
    T = fk(m20ia(), q)
    pose = ",".join(f"{v:.12f}" for v in to_xyzwpr(T))
    code, out, _ = run(capsys, "robot", "ik", "--pose", pose)
    assert code == 0
    sols = np.array(json.loads(out)["solutions"])
    assert sols.ndim == 2 and sols.shape[1] == 6 and len(sols) >= 2
    np.testing.assert_allclose(fk(m20ia(), sols), np.broadcast_to(T, (len(sols), 4, 4)),
                               atol=1e-9)
    assert np.abs(sols - q).max(axis=1).min() < 1e-9


def test_ik_unreachable_pose_exits_1_with_reason(capsys):
    code, out, err = run(capsys, "robot", "ik", "--pose", "5000,0,0,0,0,0")
    assert code == 1
    assert json.loads(out) == {"solutions": []}
    assert err.count("\n") == 1 and "unreachable" in err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["robot", "fk", "--joints", "1,2,3"], "--joints"),
        (["robot", "fk", "--joints", "a,2,3,4,5,6"], "'a' is not a number"),
        (["robot", "fk", "--joints", "nan,2,3,4,5,6"], "finite"),
        (["robot", "fk"], "required"),
        (["robot", "ik", "--pose", "1,2,3,4,5"], "--pose"),
        (["robot", "warp"], "invalid choice"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and needle in err
    assert "Traceback" not in err


def test_ik_says_when_its_kernel_is_about_to_compile(capsys, monkeypatch):
    """The first-run notice of ``robot ik``: asked about the IK's own compiled entry point
    (a numba dispatcher with an on-disk cache), printed on stderr, the JSON untouched."""
    from numba.core.registry import CPUDispatcher

    import humrep_lab.kernels as k
    from humrep_lab.robot import opw

    if k.using_aot():      # the AOT kernels never compile: the notice is the JIT path's
        assert all(hasattr(getattr(opw, name), "compiled") for _, name in k.IK_KERNELS)
        monkeypatch.setattr(k, "using_aot", lambda: False)
    else:
        assert all(isinstance(getattr(opw, name), CPUDispatcher) for _, name in k.IK_KERNELS)
    asked = []
    monkeypatch.setattr(k, "uncached_kernels",
                        lambda kernels=k.KERNELS: asked.append(kernels) or ["opw"])
    T = fk(m20ia(), fanuc_to_urdf(np.radians([15.0, 20.0, -10.0, 30.0, -60.0, 45.0])))
    code, out, err = run(capsys, "robot", "ik", "--pose",
                         ",".join(f"{v:.12f}" for v in to_xyzwpr(T)))
    assert code == 0 and json.loads(out)["solutions"]
    assert asked == [k.IK_KERNELS]
    assert err.startswith("compiling the numba kernels once") and err.count("\n") == 1
