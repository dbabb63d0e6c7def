"""The ahead-of-time kernels give the JIT kernels' results on real data, bit for bit, and
``humrep map`` on them never imports numba.

Every entry point runs in two fresh processes, ``HUMREP_KERNELS=jit`` and ``=aot``, on the
bundled CMU 14_14 jumping jacks and (when present) the shared CMU 09_06 run, with the default
cell, the trial's specimen and a hemisphere that is visible at some placements and hidden at
others; then one whole placement search. Equality is exact (NaN where NaN): both paths
compile the same numba IR of the same functions with the same options (``error_model``
included: the AOT exports only forward to the kernels' own dispatchers), without fast-math,
so LLVM may not reassociate or contract (FMA) floating-point operations and the two
instruction sets (generic x86-64 for AOT, the host CPU for JIT) round every operation the
same; transcendental functions are the same libm's in both processes. A difference is a
finding (a flag or a library that differs between the two), not round-off to tolerate.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REALDATA

ROOT = Path(__file__).resolve().parents[1]


def kernel_outputs() -> dict[str, np.ndarray]:
    """Every entry point's outputs on real trials (what both processes save)."""
    from humrep_lab.cell.clearance import (
        body_frames,
        build_scene,
        check_values,
        segment_box,
        segment_segment,
        trajectory_clearance,
    )
    from humrep_lab.cell.specimen import specimen_for_trajectory
    from humrep_lab.cell.visibility import Visibility
    from humrep_lab.demo import bundled_trial
    from humrep_lab.geometry import inv, make_pose
    from humrep_lab.mapping.evaluate import FlangeMotion, evaluate, flange_in_base, reach_margin
    from humrep_lab.mapping.optimize import (
        MappingSettings,
        _constraint_table,
        _grid,
        map_trajectory,
    )
    from humrep_lab.mapping.paths import follow_branches, unwrap_into_limits
    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.activities import window
    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.robot import m20ia
    from humrep_lab.robot.analytic_ik import ik_branches
    from humrep_lab.robot.opw import opw_vectors, solve_arm
    from instruments.optotrak.sim import default_T_R_OT, hemisphere_body

    model = m20ia()
    trials = {"cmu_14_14": bundled_trial()}
    run = REALDATA / "cmu-run" / "09_06-run.amc"
    if run.exists():
        trials["cmu_09_06"] = run
    hs = hemisphere_body()
    # the dome along tool0's x, one marker within 80 deg needed: on the bundled trial about a
    # quarter of the grid's placements keep it visible over the whole motion
    dome_x = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    vis = Visibility(default_T_R_OT(), make_pose(dome_x, [0.0, 0.0, 0.08]), hs.markers_m,
                     hs.normals, cone_deg=80.0, min_visible=1)
    s = MappingSettings(visibility=vis)
    out: dict[str, np.ndarray] = {}
    for name, path in trials.items():
        traj = read_trajectory(path, side="right")
        vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default,
                                        n_rotations=1))
        T_EE_H = vt.T_EE_H[1]
        scene = build_scene(s.cell, specimen_for_trajectory(traj), T_EE_H, model)
        every = max(1, len(traj.times) // 150)             # ~150 frames of the whole trial
        motion = FlangeMotion.from_humerus(traj.times[::every], traj.T_lab_humerus[::every],
                                           T_EE_H)
        X = _grid(s)
        ev = evaluate(model, motion, X, s.cost, scene=scene, visibility=vis)
        for field in ("q", "utilisation", "cost", "peak", "position_margin", "reach_margin",
                      "singular_frames", "unreachable_frames", "acc_peak", "start_position",
                      "clearance", "clearance_frame", "clearance_check", "visibility",
                      "visibility_frame"):
            if getattr(ev, field) is not None:      # acc_peak: None without acceleration limits
                out[f"{name}/evaluate.{field}"] = np.asarray(getattr(ev, field))
        out[f"{name}/constraints"] = _constraint_table(ev, s)
        T_R_EE = flange_in_base(motion, X[::7])
        out[f"{name}/reach_margin"] = reach_margin(model, T_R_EE)
        br = ik_branches(model, T_R_EE.reshape(-1, 4, 4))
        out[f"{name}/ik.q"], out[f"{name}/ik.singular"] = br.q, br.singular
        out[f"{name}/ik.unreachable"] = br.unreachable
        q8 = br.q.reshape(len(X[::7]), -1, 8, 6)
        out[f"{name}/follow"] = follow_branches(q8)
        out[f"{name}/unwrap"] = unwrap_into_limits(out[f"{name}/follow"], model.limits)
        T_root = np.ascontiguousarray(inv(model.chain.T_base_root) @ T_R_EE[0])
        arms = np.empty((len(T_root), 4, 2, 6))
        flags = np.empty((len(T_root), 4, 2), dtype=bool)
        for i in range(len(T_root)):
            for a in range(4):
                flags[i, a] = solve_arm(T_root[i], *opw_vectors(model), a >> 1, a & 1, arms[i, a])
        out[f"{name}/solve_arm"], out[f"{name}/solve_arm.flags"] = arms, flags
        q = np.ascontiguousarray(ev.q[0, :, 0])
        c = trajectory_clearance(scene, q)
        out[f"{name}/clearance.per_frame"], out[f"{name}/clearance.check"] = c.per_frame, c.check
        out[f"{name}/check_values"] = check_values(scene, q)
        frames = np.empty((len(q), 8, 4, 4))
        for i in range(len(q)):
            body_frames(q[i], scene.chain, frames[i])
        out[f"{name}/body_frames"] = frames
        short = window(traj, 0.0, 1.0)
        r = map_trajectory(short.times, short.T_lab_humerus, T_EE_H, model=model, settings=s,
                           specimen=specimen_for_trajectory(traj))
        out[f"{name}/map.q"], out[f"{name}/map.x"] = r.q, r.x
        out[f"{name}/map.evaluations"] = np.array(r.evaluations)
    rng = np.random.default_rng(12)
    p = rng.normal(size=(200, 4, 3))
    out["segment_segment"] = np.array([segment_segment(*v) for v in p])
    out["segment_box"] = np.array([segment_box(v[0], v[1], np.abs(v[2]) + 0.1) for v in p])
    return out


def _run(mode: str, path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HUMREP_KERNELS": mode}
    code = ("import numpy as np; "
            "from tests.test_kernels_aot import kernel_outputs; from humrep_lab.kernels import "
            f"using_aot; assert using_aot() == {mode == 'aot'}; "
            f"np.savez({str(path)!r}, **kernel_outputs())")
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=900)


@pytest.fixture(scope="module")
def built():
    from humrep_lab.kernels import aot_status

    if aot_status()[1] == "disabled":
        pytest.skip("HUMREP_KERNELS=jit: the ahead-of-time kernels are not under test")
    if aot_status()[0] is None:
        pytest.skip(f"the ahead-of-time kernels are {aot_status()[1]} "
                    "(`python -m humrep_lab.kernels` builds them; `make test` does)")


@pytest.mark.timeout(1200)
def test_aot_equals_jit_bit_for_bit_on_real_data(built, tmp_path):
    _run("jit", tmp_path / "jit.npz")
    _run("aot", tmp_path / "aot.npz")
    jit, aot = np.load(tmp_path / "jit.npz"), np.load(tmp_path / "aot.npz")
    assert sorted(jit.files) == sorted(aot.files) and len(jit.files) >= 30
    for key in jit.files:
        assert jit[key].dtype == aot[key].dtype and jit[key].shape == aot[key].shape, key
        np.testing.assert_array_equal(aot[key], jit[key], err_msg=key)
    # the data exercise both sides of each decision (not a comparison of empty results)
    ev_q = jit["cmu_14_14/evaluate.q"]
    assert np.isnan(ev_q).any() and np.isfinite(ev_q).any()
    vis = jit["cmu_14_14/evaluate.visibility"]
    assert (vis < 0).any() and (vis > 0).any()
    assert (jit["cmu_14_14/evaluate.clearance"] < 0.05).any()


@pytest.mark.timeout(300)
def test_map_on_aot_kernels_never_imports_numba(built, tmp_path):
    """The whole ``humrep map`` command in one process: numba (and llvmlite) stay unloaded."""
    from humrep_lab.demo import bundled_trial

    code = ("import sys; from humrep_lab.cli import main; "
            f"rc = main(['map', {str(bundled_trial())!r}, '--toolframes', '3', '--out', "
            f"{str(tmp_path / 'm')!r}, '--json']); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'numba', 'llvmlite'})); "
            "sys.exit(rc)")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HUMREP_KERNELS": "aot"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=280)
    assert out.returncode in (0, 1), out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert "compiling" not in out.stderr
