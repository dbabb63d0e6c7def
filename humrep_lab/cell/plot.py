"""Picture of the robot, the specimen and the cell at one frame (matplotlib, 3-D).

``humrep map ... --plot PNG`` draws the chosen mapping at its frame of minimum clearance: every
capsule of the scene as a tube (robot grey, specimen orange), the floor, the boxes, and the
closest pair in red with the segment joining their closest points.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from humrep_lab.cell.clearance import CAPSULE, Scene, body_frames, check_values
from humrep_lab.cell.links import TOOL0

Array = NDArray[np.float64]


def _tube(ax, a: Array, b: Array, r: float, color: str, alpha: float) -> None:
    """A capsule a–b of radius r as a cylinder surface with end spheres."""
    d = b - a
    L = float(np.linalg.norm(d))
    z = d / L if L > 1e-12 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    u = np.linspace(0, 2 * np.pi, 16)
    if L > 1e-12:
        s = np.array([0.0, 1.0])
        P = (a[:, None, None] + d[:, None, None] * s[None, :, None]
             + r * (x[:, None, None] * np.cos(u) + y[:, None, None] * np.sin(u)))
        ax.plot_surface(P[0], P[1], P[2], color=color, alpha=alpha, linewidth=0)
    v = np.linspace(0, np.pi, 8)
    for c in (a, b) if L > 1e-12 else (a,):
        X = c[0] + r * np.outer(np.cos(u), np.sin(v))
        Y = c[1] + r * np.outer(np.sin(u), np.sin(v))
        Z = c[2] + r * np.outer(np.ones_like(u), np.cos(v))
        ax.plot_surface(X, Y, Z, color=color, alpha=alpha, linewidth=0)


def _box_edges(ax, row: Array, color: str) -> None:
    T_box_bl = np.eye(4)
    T_box_bl[:3] = row[:12].reshape(3, 4)
    T = np.linalg.inv(T_box_bl)
    h = row[12:15]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    P = corners @ T[:3, :3].T + T[:3, 3]
    for i in range(8):
        for j in range(i + 1, 8):
            if bin(i ^ j).count("1") == 1:
                ax.plot(*P[[i, j]].T, color=color, linewidth=1)


def plot_frame(scene: Scene, q: Array, path: str | Path, title: str = "") -> Path:
    """Draw the scene at joints q (6,) into ``path`` (.png/.pdf/.svg); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from humrep_lab.fileio import atomic_path

    q = np.asarray(q, dtype=float)
    frames = np.empty((8, 4, 4))
    body_frames(q, scene.chain, frames)
    ends = np.einsum("cij,cej->cei", frames[scene.cap_body, :3, :3], scene.cap_p) \
        + frames[scene.cap_body, None, :3, 3]
    values = check_values(scene, q[None])[0]
    k = int(np.argmin(values)) if len(values) else -1
    worst = set()
    if k >= 0:
        kind, a, b = (int(v) for v in scene.checks[k])
        worst = {a} | ({b} if kind == CAPSULE else set())
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for c in range(len(scene.cap_r)):
        color = ("tab:red" if c in worst else
                 "tab:orange" if int(scene.cap_body[c]) == TOOL0 else "0.55")
        _tube(ax, ends[c, 0], ends[c, 1], float(scene.cap_r[c]), color, 0.6)
    lim = 1.6
    zf = float(scene.planes[0, 3]) if len(scene.planes) else 0.0      # the floor height
    X, Y = np.meshgrid(np.linspace(-lim, lim, 2), np.linspace(-lim, lim, 2))
    ax.plot_surface(X, Y, np.full_like(X, zf), color="tab:green", alpha=0.15)
    for row in scene.boxes:
        _box_edges(ax, row, "tab:blue")
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(zf, zf + 2.2)
    ax.set_box_aspect((2 * lim, 2 * lim, 2.2))
    ax.view_init(elev=18, azim=-60)
    ax.set_xlabel("x (m, base_link)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    head = scene.check_name(k) if k >= 0 else "no check"
    ax.set_title((title + "\n" if title else "")
                 + f"closest: {head}, {values[k] * 1000:.0f} mm (margin "
                 f"{scene.margin * 1000:.0f} mm)" if k >= 0 else title, fontsize=9)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path
