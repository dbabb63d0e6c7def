"""The check-before-the-robot picture of a trial: pose, velocity and acceleration over time.

Left column translational (humerus origin in the lab frame), right column rotational:
position xyz (m) | elevation and rotation vector relative to the first frame (deg);
linear velocity xyz and speed (m/s) | angular velocity xyz and angular speed (deg/s);
linear acceleration (m/s²) | angular acceleration (deg/s²). Kinematics from
:func:`humrep_lab.motion.kinematics.kinematics` (lab frame).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_path
from humrep_lab.geometry import log_so3
from humrep_lab.motion.kinematics import humerus_elevation, kinematics
from humrep_lab.motion.trajectory import Trajectory

_FORMATS = {".png", ".pdf", ".svg"}
_AXES = ("x", "y", "z")


def plot_trajectory(traj: Trajectory, path: str | Path, *, title: str | None = None,
                    dpi: int = 120) -> Path:
    """Write the kinematics figure of ``traj`` to ``path`` (.png, .pdf or .svg), atomically.

    Needs at least 3 finite frames (the derivative stencil). Returns the path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if path.suffix.lower() not in _FORMATS:
        raise InputFormatError(f"cannot plot to {path.name!r}", path=path, field="--out",
                               expected="a .png, .pdf or .svg file name")
    kin = kinematics(traj)
    t = traj.times
    p = traj.T_lab_humerus[:, :3, 3]
    R = traj.T_lab_humerus[:, :3, :3]
    rotvec = np.degrees(log_so3(R @ R[0].T))      # spatial, relative to the first frame
    elev = np.degrees(humerus_elevation(traj))
    elev_ref = "thorax" if traj.T_lab_thorax is not None else "lab vertical"

    fig, ax = plt.subplots(3, 2, figsize=(12, 9), sharex=True, constrained_layout=True)
    rows = [
        (p, None, "position (m)", None),
        (kin.v_lab, kin.speed, "linear velocity (m/s)", "speed"),
        (kin.a_lab, None, "linear acceleration (m/s²)", None),
    ]
    for r, (xyz, mag, label, mag_label) in enumerate(rows):
        for j in range(3):
            ax[r, 0].plot(t, xyz[:, j], lw=1, label=_AXES[j])
        if mag is not None:
            ax[r, 0].plot(t, mag, "k", lw=1.2, label=mag_label)
        ax[r, 0].set_ylabel(label)
    for j in range(3):
        ax[0, 1].plot(t, rotvec[:, j], lw=1, label=f"rotvec {_AXES[j]}")
        ax[1, 1].plot(t, np.degrees(kin.w_lab[:, j]), lw=1, label=_AXES[j])
        ax[2, 1].plot(t, np.degrees(kin.alpha_lab[:, j]), lw=1, label=_AXES[j])
    ax[0, 1].plot(t, elev, "k", lw=1.2, label=f"elevation ({elev_ref})")
    ax[1, 1].plot(t, np.degrees(kin.angular_speed), "k", lw=1.2, label="angular speed")
    ax[0, 1].set_ylabel("orientation (deg)")
    ax[1, 1].set_ylabel("angular velocity (deg/s)")
    ax[2, 1].set_ylabel("angular acceleration (deg/s²)")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
        a.legend(loc="upper right", fontsize=7, ncol=2)
    for a in ax[2]:
        a.set_xlabel("time (s)")
    if title is None:
        name = Path(traj.source).name if traj.source else "trajectory"
        side = f", {traj.side} humerus" if traj.side else ""
        act = f", {traj.activity}" if traj.activity else ""
        title = f"{name}{side}{act}: {len(traj)} frames, {traj.rate:.4g} Hz, " \
                f"{traj.duration:.3f} s (lab frame)"
    fig.suptitle(title, fontsize=10)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format=path.suffix.lower().lstrip("."))
    finally:
        plt.close(fig)
    return path
