"""The M-20iA robot model: kinematic chain from the bundled URDF, OPW parameters, joint limits.

The model is an immutable description (pinocchio's model/data split): kinematics functions take
it as their first argument and allocate their own scratch arrays, so one model can be shared by
threads. Frames: ``base_link`` (URDF root, on the floor), ``base`` (FANUC world: on the J1 axis at
the J2 height, 0.525 m above ``base_link``) and ``tool0`` (flange, z out of the flange). Public
kinematics are expressed in ``base``, the frame the controller and the study use.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import inv, make_pose, rot_x, rot_y, rot_z

Array = NDArray[np.float64]

JOINT_NAMES = ("joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6")


@dataclass(frozen=True)
class JointChain:
    """A serial chain of revolute joints read from a URDF.

    ``origins[i]`` is the pose of joint i's frame in its parent link at q = 0 (URDF ``<origin>``),
    ``axes[i]`` the unit rotation axis in that frame. ``T_base_root`` places the chain root
    (``base_link``) in the public base frame and ``T_last_tool`` the tool frame on the last link.
    """

    names: tuple[str, ...]
    origins: Array          # (6, 4, 4)
    axes: Array             # (6, 3)
    T_base_root: Array      # (4, 4)
    T_last_tool: Array      # (4, 4)
    lower: Array            # (6,) rad, URDF convention, as written in the URDF
    upper: Array            # (6,) rad
    velocity: Array         # (6,) rad/s


@dataclass(frozen=True)
class OPWParameters:
    """Ortho-parallel-wrist parameters (Brandstötter et al. 2014) in m, of ``base_link``→``tool0``.

    ``q_urdf = (theta_opw + offsets) * signs`` per joint, the convention of the published
    M-20iA file (fanuc_m20ia_support/config/opw_parameters_m20ia.yaml).
    """

    a1: float = 0.150
    a2: float = -0.250
    b: float = 0.0
    c1: float = 0.525
    c2: float = 0.790
    c3: float = 0.835
    c4: float = 0.100
    offsets: tuple[float, ...] = (0.0, 0.0, -np.pi / 2, 0.0, 0.0, np.pi)
    signs: tuple[float, ...] = (1.0, 1.0, -1.0, -1.0, -1.0, -1.0)


def _deg(values: tuple[float, ...]) -> Array:
    return np.radians(np.asarray(values, dtype=float))


@dataclass(frozen=True)
class JointLimits:
    """Joint limits **in the controller's (FANUC) convention**: J3_fanuc = θ3 − θ2.

    Position limits are the manual's default ranges (J1 ±170°, J2 −100…160°, J3 −185…273.12°,
    J4 ±200°, J5 ±140°, J6 ±270°), velocity limits the mechanical maxima (195, 175, 180, 360, 360,
    550 °/s). Whether FANUC applies the J3 speed limit to its own J3 or to the URDF joint is not
    public; with ``j3_velocity_on_urdf_too`` (default) both must respect it (conservative).

    Acceleration limits are not published by FANUC. **This is the place to set them** when they
    are known (e.g. read from the controller's tables): ``acceleration`` in rad/s² per joint in
    the FANUC convention; ``None`` means "not checked". A ``J2/J3`` interaction envelope
    (``$JNT23_UPLIM``/``$JNT23_LOWLI``) is not modelled.
    """

    lower: Array = field(default_factory=lambda: _deg((-170, -100, -185, -200, -140, -270)))
    upper: Array = field(default_factory=lambda: _deg((170, 160, 273.12, 200, 140, 270)))
    velocity: Array = field(default_factory=lambda: _deg((195, 175, 180, 360, 360, 550)))
    acceleration: Array | None = None
    j3_velocity_on_urdf_too: bool = True

    def __post_init__(self) -> None:
        for name in ("lower", "upper", "velocity"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (6,):
                raise ValueError(f"JointLimits.{name}: expected (6,), got {arr.shape}")
            object.__setattr__(self, name, arr)
        if np.any(self.lower >= self.upper):
            raise ValueError("JointLimits: expected lower < upper for every joint")
        if np.any(self.velocity <= 0):
            raise ValueError("JointLimits.velocity: expected > 0 rad/s for every joint")
        if self.acceleration is not None:
            acc = np.asarray(self.acceleration, dtype=float)
            if acc.shape != (6,) or np.any(acc <= 0):
                raise ValueError("JointLimits.acceleration: expected six values > 0 rad/s^2")
            object.__setattr__(self, "acceleration", acc)


@dataclass(frozen=True)
class RobotModel:
    """Immutable robot description: URDF text, parsed chain, OPW parameters and limits."""

    name: str
    urdf: str
    chain: JointChain
    opw: OPWParameters
    limits: JointLimits


def _floats(text: str | None, n: int, where: str, default: str) -> Array:
    raw = (text if text is not None else default).split()
    try:
        vals = np.array([float(v) for v in raw])
    except ValueError:
        vals = np.array([])
    if vals.shape != (n,):
        raise InputFormatError(f"bad value {text!r}", field=where, expected=f"{n} numbers")
    return vals


def _origin(el: ET.Element | None, where: str) -> Array:
    if el is None:
        return np.eye(4)
    xyz = _floats(el.get("xyz"), 3, f"{where}/origin@xyz", "0 0 0")
    r, p, y = _floats(el.get("rpy"), 3, f"{where}/origin@rpy", "0 0 0")
    return make_pose(rot_z(y) @ rot_y(p) @ rot_x(r), xyz)  # URDF rpy: fixed-axis roll-pitch-yaw


def parse_urdf_chain(urdf: str, root: str = "base_link", tip: str = "tool0",
                     base: str = "base") -> JointChain:
    """Parse the revolute chain ``root``→``tip`` of a URDF and the fixed ``root``→``base`` joint."""
    try:
        robot = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise InputFormatError(f"not valid XML: {exc}", field="urdf") from None
    by_child: dict[str, ET.Element] = {}
    for j in robot.iter("joint"):
        child = j.find("child")
        if child is not None:
            by_child[child.get("link", "")] = j
    chain: list[ET.Element] = []
    link = tip
    while link != root:
        j = by_child.get(link)
        if j is None:
            raise InputFormatError(f"no joint leads to link {link!r}", field="urdf",
                                   expected=f"a chain from {root!r} to {tip!r}")
        chain.append(j)
        parent = j.find("parent")
        link = parent.get("link", "") if parent is not None else ""
    chain.reverse()
    revolute = [j for j in chain if j.get("type") in ("revolute", "continuous")]
    names = tuple(j.get("name", "") for j in revolute)
    if len(revolute) != 6 or any(j.get("type") != "revolute" for j in chain[:6]):
        raise InputFormatError(f"expected 6 revolute joints first, got {names}", field="urdf")
    origins = np.stack([_origin(j.find("origin"), j.get("name", "")) for j in revolute])
    axes = np.stack([_floats((j.find("axis").get("xyz") if j.find("axis") is not None else None),
                             3, f"{j.get('name')}/axis", "1 0 0") for j in revolute])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    T_last_tool = np.eye(4)
    for j in chain[6:]:
        T_last_tool = T_last_tool @ _origin(j.find("origin"), j.get("name", ""))
    lims = [j.find("limit") for j in revolute]
    if any(lim is None for lim in lims):
        raise InputFormatError("every revolute joint needs a <limit>", field="urdf")
    lower = np.array([float(lim.get("lower", "nan")) for lim in lims])   # type: ignore[union-attr]
    upper = np.array([float(lim.get("upper", "nan")) for lim in lims])   # type: ignore[union-attr]
    vel = np.array([float(lim.get("velocity", "nan")) for lim in lims])  # type: ignore[union-attr]
    jb = by_child.get(base)
    T_root_base = _origin(jb.find("origin"), base) if jb is not None else np.eye(4)
    return JointChain(names=names, origins=origins, axes=axes, T_base_root=inv(T_root_base),
                      T_last_tool=T_last_tool, lower=lower, upper=upper, velocity=vel)


@functools.cache
def m20ia() -> RobotModel:
    """The bundled FANUC M-20iA model (loaded once; immutable, safe to share)."""
    urdf = resources.files("humrep_lab.robot").joinpath("data/m20ia.urdf").read_text()
    chain = parse_urdf_chain(urdf)
    if chain.names != JOINT_NAMES:
        raise InputFormatError(f"unexpected joint names {chain.names}", field="urdf")
    return RobotModel(name="FANUC M-20iA", urdf=urdf, chain=chain, opw=OPWParameters(),
                      limits=JointLimits())
