"""Acclaim ASF (skeleton) and AMC (motion) files: parsing and forward kinematics.

Conventions (Acclaim, as CMU's mocapPlayer; checked against the HDM05 C3D markers):

* Euler matrices: for an axis list such as ``XYZ`` (or dofs ``rx ry rz``) the first axis listed
  is applied first about fixed axes, ``E = Rz(c) Ry(b) Rx(a)``.
* Per bone ``C = E(axis line)`` (the bone's local axes in the rest pose), ``M = E(AMC dofs)``,
  global rotation ``R_bone = R_parent C M C^T``; the bone starts at its parent's end and ends at
  ``start + R_bone (direction * length)``. The root: ``R_root = C_root E(root dofs) C_root^T``,
  ``p_root`` = the AMC translation.
* Units: ASF lengths are multiplied by ``length_unit_m / length`` from ``:units length`` (Vicon
  ASF files are in inches scaled by ``length``: CMU/HDM05 ``length 0.45`` gives 0.0254/0.45 =
  0.056444 m per unit). Angles follow ``:units angle deg|rad``.
* Lab frame: the ASF world is y-up, with the rest pose facing +z and the subject's left at +x.
  Every output is rotated into our z-up lab by ``P_LAB_ASF`` (lab x = ASF z, lab y = ASF x,
  lab z = ASF y; a proper rotation), which is also the HDM05 C3D frame.

Anatomical frames built from the skeleton (in the lab frame, metres):

* Humerus: origin at the bone's start (the shoulder joint, end of the clavicle); z = proximal
  along the bone (``-direction``); y = the direction in which the forearm moves when the elbow
  flexes (positive ``rx`` of the child radius, limits -10..170 deg), i.e. anterior (ISB X_h);
  x = y × z (ISB Z_h, to the subject's right for both arms). For the right arm this is the
  reference pipeline's frame (x lateral, y anterior, z superior).
* Thorax (ISB axes): X forward (ASF +z at rest), Y up (ASF +y), Z right (ASF -x), rotated with
  the ``thorax`` bone; origin at the thorax bone's end (top of the thorax, where the neck and
  clavicles attach: the skeleton point closest to IJ).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import make_pose, rot_x, rot_y, rot_z
from humrep_lab.motion.trajectory import Side, Trajectory

Array = NDArray[np.float64]

#: Rotation taking ASF (y-up) coordinates to the lab (z-up): ``p_lab = P_LAB_ASF @ p_asf``.
P_LAB_ASF: Array = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
INCH_M = 0.0254
DEFAULT_RATE_HZ = 120.0
_ROT_DOFS = ("rx", "ry", "rz")
_ROOT_CHANNELS = ("tx", "ty", "tz", "rx", "ry", "rz")
_AXIS_FUN = {"x": rot_x, "y": rot_y, "z": rot_z}


def euler_matrix(angles: Array, axes: str) -> Array:
    """Fixed-axes Euler rotations (..., 3, 3) from angles (..., k) rad; the first axis in
    ``axes`` (e.g. ``"xyz"``) is applied first: ``E = Rz @ Ry @ Rx``."""
    angles = np.asarray(angles, dtype=float)
    R = np.broadcast_to(np.eye(3), (*angles.shape[:-1], 3, 3)).copy()
    for k, ax in enumerate(axes.lower()):
        R = _AXIS_FUN[ax](angles[..., k]) @ R
    return R


# ----------------------------------------------------------------------------------------------
# ASF
@dataclass(frozen=True, eq=False)
class AsfBone:
    """One ASF bone: unit ``direction`` (3,) and ``length`` (ASF units) in the rest-pose world,
    ``C`` (3, 3) its local axes at rest, ``dofs`` the AMC channels in file order."""

    name: str
    direction: Array
    length: float
    C: Array
    dofs: tuple[str, ...]
    line: int


@dataclass(frozen=True, eq=False)
class AsfSkeleton:
    """A parsed ASF file. ``order`` lists bone names parents-first (``"root"`` first)."""

    name: str
    path: str | None
    length_scale: float
    angle_unit: str
    metres_per_unit: float
    root_order: tuple[str, ...]
    root_axis: str
    root_C: Array
    bones: Mapping[str, AsfBone]
    parent: Mapping[str, str]
    order: tuple[str, ...]

    def children(self, name: str) -> tuple[str, ...]:
        """Direct children of a bone (or of ``"root"``)."""
        return tuple(b for b in self.order[1:] if self.parent[b] == name)

    @property
    def angle_factor(self) -> float:
        """Factor from file angles to rad."""
        return np.pi / 180.0 if self.angle_unit == "deg" else 1.0


def _strip(line: str) -> str:
    return line.split("#", 1)[0].strip()


def _floats(tokens: list[str], n: int, *, path: str | None, line: int, fld: str) -> Array:
    if len(tokens) != n:
        raise InputFormatError(f"got {len(tokens)} values", path=path, line=line, field=fld,
                               expected=f"{n} numbers")
    try:
        vals = np.array([float(t) for t in tokens])
    except ValueError:
        raise InputFormatError(f"not a number in {' '.join(tokens)!r}", path=path, line=line,
                               field=fld, expected=f"{n} numbers") from None
    if not np.all(np.isfinite(vals)):
        raise InputFormatError("non-finite value", path=path, line=line, field=fld,
                               expected="finite numbers")
    return vals


def _axis_order(tok: str, *, path: str | None, line: int, fld: str) -> str:
    order = tok.lower()
    if len(order) != 3 or sorted(order) != ["x", "y", "z"]:
        raise InputFormatError(f"bad axis order {tok!r}", path=path, line=line, field=fld,
                               expected="a permutation of XYZ")
    return order


def parse_asf(text: str, *, path: str | Path | None = None,
              length_unit_m: float = INCH_M) -> AsfSkeleton:
    """Parse ASF text. ``length_unit_m`` is the length of one unscaled file unit in m (inches
    for Vicon/CMU/HDM05). Raises :class:`InputFormatError` naming line and field."""
    p = None if path is None else str(path)
    lines = [(i + 1, _strip(s)) for i, s in enumerate(text.splitlines())]
    lines = [(i, s) for i, s in lines if s]
    name = ""
    length_scale = 1.0
    angle_unit = "deg"
    root_order: tuple[str, ...] = _ROOT_CHANNELS
    root_axis = "xyz"
    root_orient = np.zeros(3)
    raw_bones: list[dict] = []
    hierarchy: list[tuple[int, list[str]]] = []
    section = ""
    current: dict | None = None
    in_hier = False
    for ln, s in lines:
        tok = s.split()
        key = tok[0].lower()
        if key.startswith(":"):
            if current is not None:
                raise InputFormatError("bone block not closed", path=p, line=current["line"],
                                       field="bonedata", expected="'end'")
            section = key[1:]
            if section == "name":
                name = " ".join(tok[1:])
            continue
        if section == "units":
            if key == "length" and len(tok) >= 2:
                length_scale = float(_floats(tok[1:2], 1, path=p, line=ln, fld="units length")[0])
                if length_scale <= 0:
                    raise InputFormatError("length scale must be positive", path=p, line=ln,
                                           field="units length", expected="> 0")
            elif key == "angle" and len(tok) >= 2:
                angle_unit = tok[1].lower()
                if angle_unit not in ("deg", "rad"):
                    raise InputFormatError(f"unknown angle unit {tok[1]!r}", path=p, line=ln,
                                           field="units angle", expected="deg or rad")
        elif section == "root":
            if key == "order":
                root_order = tuple(t.lower() for t in tok[1:])
                if sorted(root_order) != sorted(_ROOT_CHANNELS):
                    raise InputFormatError(f"bad root order {' '.join(tok[1:])!r}", path=p,
                                           line=ln, field="root order",
                                           expected="a permutation of TX TY TZ RX RY RZ")
            elif key == "axis":
                if len(tok) != 2:
                    raise InputFormatError("bad root axis", path=p, line=ln, field="root axis",
                                           expected="one axis order such as XYZ")
                root_axis = _axis_order(tok[1], path=p, line=ln, fld="root axis")
            elif key == "orientation":
                root_orient = _floats(tok[1:], 3, path=p, line=ln, fld="root orientation")
        elif section == "bonedata":
            if key == "begin":
                if current is not None:
                    raise InputFormatError("nested 'begin'", path=p, line=ln, field="bonedata",
                                           expected="'end' first")
                current = {"line": ln, "dofs": ()}
            elif key == "end":
                if current is None:
                    raise InputFormatError("'end' without 'begin'", path=p, line=ln,
                                           field="bonedata")
                raw_bones.append(current)
                current = None
            elif current is None:
                if key == "limits" or s.startswith("("):
                    continue
                raise InputFormatError(f"unexpected {tok[0]!r} outside a bone block", path=p,
                                       line=ln, field="bonedata", expected="'begin'")
            elif key == "name":
                if len(tok) != 2:
                    raise InputFormatError("bad bone name", path=p, line=ln, field="name",
                                           expected="one word")
                current["name"] = tok[1]
            elif key == "direction":
                current["direction"] = _floats(tok[1:], 3, path=p, line=ln, fld="direction")
            elif key == "length":
                current["length"] = float(_floats(tok[1:], 1, path=p, line=ln, fld="length")[0])
            elif key == "axis":
                if len(tok) != 5:
                    raise InputFormatError("bad axis line", path=p, line=ln, field="axis",
                                           expected="3 angles and an order such as XYZ")
                current["axis"] = (_floats(tok[1:4], 3, path=p, line=ln, fld="axis"),
                                   _axis_order(tok[4], path=p, line=ln, fld="axis"), ln)
            elif key == "dof":
                dofs = tuple(t.lower() for t in tok[1:])
                bad = [d for d in dofs if d not in _ROT_DOFS]
                if bad or len(set(dofs)) != len(dofs) or not dofs:
                    raise InputFormatError(f"unsupported dof list {' '.join(tok[1:])!r}",
                                           path=p, line=ln, field="dof",
                                           expected="distinct rx, ry, rz")
                current["dofs"] = dofs
            # id, limits, bodymass, cofmass ... are not needed
        elif section == "hierarchy":
            if key == "begin":
                in_hier = True
            elif key == "end":
                in_hier = False
            elif in_hier:
                hierarchy.append((ln, tok))
    if current is not None:
        raise InputFormatError("bone block not closed", path=p, line=current["line"],
                               field="bonedata", expected="'end'")
    fac = np.pi / 180.0 if angle_unit == "deg" else 1.0
    bones: dict[str, AsfBone] = {}
    for b in raw_bones:
        for req in ("name", "direction", "length", "axis"):
            if req not in b:
                raise InputFormatError(f"bone has no '{req}'", path=p, line=b["line"],
                                       field=req)
        if b["name"] in bones or b["name"] == "root":
            raise InputFormatError(f"duplicate bone {b['name']!r}", path=p, line=b["line"],
                                   field="name", expected="unique names")
        d = b["direction"]
        norm = float(np.linalg.norm(d))
        if not (norm > 1e-9) or b["length"] < 0:
            raise InputFormatError("zero direction or negative length", path=p, line=b["line"],
                                   field="direction", expected="a unit vector, length >= 0")
        angles, order, _ = b["axis"]
        bones[b["name"]] = AsfBone(name=b["name"], direction=d / norm, length=b["length"],
                                   C=euler_matrix(angles * fac, order), dofs=b["dofs"],
                                   line=b["line"])
    parent: dict[str, str] = {}
    for ln, tok in hierarchy:
        par, kids = tok[0], tok[1:]
        if par != "root" and par not in bones:
            raise InputFormatError(f"unknown parent {par!r}", path=p, line=ln,
                                   field="hierarchy", expected="a bone defined in :bonedata")
        for k in kids:
            if k not in bones:
                raise InputFormatError(f"unknown bone {k!r}", path=p, line=ln,
                                       field="hierarchy", expected="a bone defined in :bonedata")
            if k in parent:
                raise InputFormatError(f"bone {k!r} has two parents", path=p, line=ln,
                                       field="hierarchy")
            parent[k] = par
    order = ["root"]
    placed = {"root"}
    frontier = ["root"]
    while frontier:
        nxt = []
        for par in frontier:
            for k in parent:
                if parent[k] == par and k not in placed:
                    placed.add(k)
                    order.append(k)
                    nxt.append(k)
        frontier = nxt
    missing = [b for b in bones if b not in placed]
    if missing:
        raise InputFormatError(f"bones not connected to root: {', '.join(missing)}", path=p,
                               field="hierarchy", expected="every bone reachable from root")
    return AsfSkeleton(name=name, path=p, length_scale=length_scale, angle_unit=angle_unit,
                       metres_per_unit=length_unit_m / length_scale, root_order=root_order,
                       root_axis=root_axis, root_C=euler_matrix(root_orient * fac, root_axis),
                       bones=bones, parent=parent, order=tuple(order))


def read_asf(path: str | Path, *, length_unit_m: float = INCH_M) -> AsfSkeleton:
    """Read an ASF skeleton file (see :func:`parse_asf`)."""
    return parse_asf(_read_text(path), path=path, length_unit_m=length_unit_m)


def _read_text(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="latin-1")
    except OSError as exc:
        raise InputFormatError(f"cannot read file: {exc.strerror}", path=path) from None


# ----------------------------------------------------------------------------------------------
# AMC
def _token_counts(rests: list[str]) -> NDArray[np.int64]:
    """Number of whitespace-separated tokens in each string (vectorized over the bytes)."""
    if not rests:
        return np.zeros(0, dtype=np.int64)
    buf = np.frombuffer(("\n".join(rests) + "\n").encode("latin-1", "replace"), dtype=np.uint8)
    space = (buf == 32) | (buf == 10) | (buf == 13) | (buf == 9) | (buf == 11) | (buf == 12)
    prev_space = np.concatenate([[True], space[:-1]])
    starts = ~space & prev_space
    ends = np.flatnonzero(buf == 10)
    line_start = np.concatenate([[0], ends[:-1] + 1])
    return np.add.reduceat(starts.astype(np.int64), line_start) if len(buf) else starts
@dataclass(frozen=True, eq=False)
class AmcMotion:
    """Raw AMC channels: ``frames`` (N,) frame numbers, ``values[bone]`` (N, ndof) in file units
    (angles as in the file, root translation in ASF length units), dof order as in the ASF."""

    frames: NDArray[np.int64]
    values: Mapping[str, Array]
    angle_unit: str


def parse_amc(text: str, skeleton: AsfSkeleton, *, path: str | Path | None = None) -> AmcMotion:
    """Parse AMC text against its skeleton, vectorized over frames.

    Every frame is a line holding its number followed by one line per bone (``name v1 v2 ...``,
    any order). Bones with dofs that never appear count as zero; a bone that appears in some
    frames only, an unknown bone, a wrong count or a non-numeric value raises
    :class:`InputFormatError` with the line and the bone as field.
    """
    p = None if path is None else str(path)
    if "\t" in text:
        text = text.replace("\t", " ")
    raw = text.splitlines()
    angle_unit = skeleton.angle_unit
    first = None
    for i, line in enumerate(raw):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        if s.startswith(":"):
            key = s.split()[0].upper()
            if key == ":RADIANS":
                angle_unit = "rad"
            elif key == ":DEGREES":
                angle_unit = "deg"
            continue
        if s.isdigit():
            first = i
            break
        raise InputFormatError(f"unexpected {s[:30]!r} before the first frame", path=p,
                               line=i + 1, field="header", expected="a frame number")
    if first is None:
        raise InputFormatError("no frames", path=p, field="frames", expected="frame lines")
    st = [s.strip() for s in raw[first:]]
    # 2 = frame number, 1 = data line, 0 = blank or comment
    kind = np.array([2 if s.isdigit() else (1 if s and s[0] != "#" else 0) for s in st],
                    dtype=np.int8)
    keep = np.flatnonzero(kind > 0)
    is_frame = kind[keep] == 2
    line_no = keep + first + 1
    frame_pos = keep[is_frame]
    frames = np.array([int(st[j]) for j in frame_pos], dtype=np.int64)
    if len(frames) > 1 and np.any(np.diff(frames) != 1):
        k = int(np.flatnonzero(np.diff(frames) != 1)[0]) + 1
        raise InputFormatError(f"frame {frames[k]} follows {frames[k - 1]}",
                               path=p, line=int(line_no[is_frame][k]), field="frame",
                               expected="consecutive frame numbers")
    frame_idx = np.cumsum(is_frame) - 1
    data_pos = np.flatnonzero(~is_frame)
    heads = [st[j].partition(" ") for j in keep[data_pos]]
    names = [h[0] for h in heads]
    rests = [h[2] for h in heads]
    channels: dict[str, tuple[str, ...]] = {"root": skeleton.root_order}
    channels.update({b.name: b.dofs for b in skeleton.bones.values() if b.dofs})
    bone_names = list(channels)
    bone_id_of = {n: k for k, n in enumerate(bone_names)}
    ids = np.array([bone_id_of.get(n, -1) for n in names], dtype=np.int64)
    if np.any(ids < 0):
        j = int(np.flatnonzero(ids < 0)[0])
        raise InputFormatError(f"unknown bone {names[j][:40]!r}", path=p,
                               line=int(line_no[data_pos[j]]), field=names[j][:40],
                               expected="a bone of the ASF with dofs")
    ndof = np.array([len(channels[n]) for n in bone_names], dtype=np.int64)
    counts = _token_counts(rests)
    bad = np.flatnonzero(counts != ndof[ids])
    if len(bad):
        j = int(bad[0])
        raise InputFormatError(f"got {counts[j]} values", path=p, line=int(line_no[data_pos[j]]),
                               field=names[j], expected=f"{ndof[ids[j]]} values "
                               f"({' '.join(channels[names[j]])})")
    try:
        nums = np.array(" ".join(rests).split(), dtype=float)
    except ValueError:
        nums = None
    if nums is None or not np.all(np.isfinite(nums)):
        for j, rest in enumerate(rests):
            try:
                ok = all(np.isfinite(float(v)) for v in rest.split())
            except ValueError:
                ok = False
            if not ok:
                raise InputFormatError(f"not a finite number in {rest[:60]!r}",
                                       path=p, line=int(line_no[data_pos[j]]), field=names[j],
                                       expected="finite numbers")
    assert nums is not None
    n = len(frames)
    fidx = frame_idx[data_pos]
    pair = fidx * len(bone_names) + ids
    seen = np.bincount(pair, minlength=n * len(bone_names)).reshape(n, len(bone_names))
    if np.any(seen > 1):
        f, b = (int(v[0]) for v in np.nonzero(seen > 1))
        raise InputFormatError(f"bone {bone_names[b]!r} given twice in frame {frames[f]}",
                               path=p, line=int(line_no[is_frame][f]), field=bone_names[b],
                               expected="one line per bone and frame")
    partial = np.flatnonzero(np.any(seen == 0, axis=0) & np.any(seen == 1, axis=0))
    if seen[:, bone_id_of["root"]].min(initial=1) == 0 or len(partial):
        b = bone_id_of["root"] if seen[:, bone_id_of["root"]].min() == 0 else int(partial[0])
        f = int(np.flatnonzero(seen[:, b] == 0)[0])
        raise InputFormatError(f"bone {bone_names[b]!r} missing from frame {frames[f]}",
                               path=p, line=int(line_no[is_frame][f]), field=bone_names[b],
                               expected="every bone in every frame")
    offset = np.concatenate([[0], np.cumsum(ndof)[:-1]])
    table = np.zeros((n, int(ndof.sum())))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    within = np.arange(len(nums)) - np.repeat(starts, counts)
    cols = np.repeat(offset[ids], counts) + within
    rows = np.repeat(fidx, counts)
    table[rows, cols] = nums
    values = {nm: table[:, offset[k]:offset[k] + ndof[k]] for k, nm in enumerate(bone_names)}
    return AmcMotion(frames=frames, values=values, angle_unit=angle_unit)


# ----------------------------------------------------------------------------------------------
# Forward kinematics
@dataclass(frozen=True, eq=False)
class SkeletonMotion:
    """All bones of a skeleton over N frames, in the z-up lab frame, metres.

    ``start[b]``/``end[b]`` (N, 3) are the bone's proximal and distal joint positions;
    ``R_lab_bone[b]`` (N, 3, 3) the bone's ASF local axes (rest value ``P_LAB_ASF @ C``);
    ``R_rest[b]`` (N, 3, 3) the ASF global rotation ``R_bone`` (from the rest pose, in ASF
    coordinates). For ``"root"`` start = end = the pelvis (root) position.
    """

    times: Array
    skeleton: AsfSkeleton
    start: Mapping[str, Array]
    end: Mapping[str, Array]
    R_lab_bone: Mapping[str, Array]
    R_rest: Mapping[str, Array] = field(repr=False)
    source: str = ""

    @property
    def root_position(self) -> Array:
        """Pelvis (root) position (N, 3) in m, lab frame."""
        return self.start["root"]

    def pose(self, bone: str) -> Array:
        """Poses (N, 4, 4) of a bone's local ASF axes, origin at its proximal joint."""
        return make_pose(self.R_lab_bone[bone], self.start[bone])

    def humerus_axes(self, side: Side) -> Array:
        """Anatomical humerus axes at rest (3, 3), columns x, y, z in ASF coordinates."""
        return _humerus_axes(self.skeleton, side)

    def T_lab_humerus(self, side: Side) -> Array:
        """Humerus poses (N, 4, 4): origin at the shoulder joint, z proximal, y anterior."""
        bone = _side_bone(self.skeleton, side, "humerus")
        R = P_LAB_ASF @ self.R_rest[bone] @ _humerus_axes(self.skeleton, side)
        return make_pose(R, self.start[bone])

    def T_lab_thorax(self) -> Array:
        """ISB thorax poses (N, 4, 4): X forward, Y up, Z right; origin at the thorax top."""
        if "thorax" not in self.skeleton.bones:
            raise InputFormatError("skeleton has no 'thorax' bone", path=self.skeleton.path,
                                   field="bonedata", expected="a bone named thorax")
        B = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # cols X, Y, Z
        R = P_LAB_ASF @ self.R_rest["thorax"] @ B
        return make_pose(R, self.end["thorax"])


def _side_bone(skel: AsfSkeleton, side: Side, part: str) -> str:
    if side not in ("right", "left"):
        raise ValueError(f"side: expected 'right' or 'left', got {side!r}")
    name = ("r" if side == "right" else "l") + part
    if name not in skel.bones:
        raise InputFormatError(f"skeleton has no {name!r} bone", path=skel.path,
                               field="bonedata", expected=f"a bone named {name}")
    return name


def _humerus_axes(skel: AsfSkeleton, side: Side) -> Array:
    """Columns x, y, z of the anatomical humerus frame at rest (ASF coordinates)."""
    hum = _side_bone(skel, side, "humerus")
    kids = [k for k in skel.children(hum) if "rx" in skel.bones[k].dofs]
    if not kids:
        raise InputFormatError(f"{hum!r} has no child with an 'rx' (elbow flexion) dof",
                               path=skel.path, line=skel.bones[hum].line, field="hierarchy",
                               expected="a radius bone below the humerus")
    fore = skel.bones[kids[0]]
    z = -skel.bones[hum].direction
    a = fore.C[:, 0]
    move = np.cross(a, fore.direction)  # forearm velocity for a positive flexion rate
    y = move - np.dot(move, z) * z
    ny = np.linalg.norm(y)
    if ny < 1e-6:
        raise InputFormatError("elbow flexion axis is parallel to the humerus", path=skel.path,
                               line=fore.line, field="axis", expected="a hinge across the bone")
    y = y / ny
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def forward_kinematics(skeleton: AsfSkeleton, motion: AmcMotion, *,
                       rate: float = DEFAULT_RATE_HZ, source: str = "") -> SkeletonMotion:
    """Bone positions and rotations for every frame (vectorized over frames)."""
    n = len(motion.frames)
    fac = np.pi / 180.0 if motion.angle_unit == "deg" else 1.0
    scale = skeleton.metres_per_unit
    root_vals = motion.values.get("root", np.zeros((n, 6)))
    ch = {c: root_vals[:, k] for k, c in enumerate(skeleton.root_order)}
    t_root = np.column_stack([ch["tx"], ch["ty"], ch["tz"]]) * scale
    ang = np.column_stack([ch["r" + a] for a in skeleton.root_axis]) * fac
    Cr = skeleton.root_C
    R_root = Cr @ euler_matrix(ang, skeleton.root_axis) @ Cr.T
    R: dict[str, Array] = {"root": R_root}
    start: dict[str, Array] = {"root": t_root}
    end: dict[str, Array] = {"root": t_root}
    for name in skeleton.order[1:]:
        bone = skeleton.bones[name]
        par = skeleton.parent[name]
        if bone.dofs:
            vals = motion.values.get(name, np.zeros((n, len(bone.dofs)))) * fac
            M = euler_matrix(vals, "".join(d[1] for d in bone.dofs))
            Rb = R[par] @ (bone.C @ M @ bone.C.T)
        else:
            Rb = R[par]
        R[name] = Rb
        start[name] = end[par]
        end[name] = end[par] + Rb @ (bone.direction * bone.length * scale)
    lab_start = {k: v @ P_LAB_ASF.T for k, v in start.items()}
    lab_end = {k: v @ P_LAB_ASF.T for k, v in end.items()}
    C_of = {k: (skeleton.root_C if k == "root" else skeleton.bones[k].C) for k in R}
    R_lab = {k: P_LAB_ASF @ v @ C_of[k] for k, v in R.items()}
    times = (motion.frames - motion.frames[0]) / rate if n else np.zeros(0)
    return SkeletonMotion(times=times.astype(float), skeleton=skeleton, start=lab_start,
                          end=lab_end, R_lab_bone=R_lab, R_rest=R, source=source)


# ----------------------------------------------------------------------------------------------
# Files
def find_asf(amc_path: str | Path) -> Path:
    """The ASF skeleton of an AMC file in the same folder.

    Matches CMU ``14_14.amc`` -> ``14.asf``, ``09_06-run.amc`` -> ``09-run.asf`` and HDM05
    ``HDM_dg_06-03_03_120.amc`` -> ``HDM_dg.asf``; otherwise the only ``.asf`` of the folder.
    """
    amc = Path(amc_path)
    cands = sorted(amc.parent.glob("*.asf")) + sorted(amc.parent.glob("*.ASF"))
    stem = amc.stem
    hits = []
    for c in cands:
        s = c.stem
        subj, dash, suffix = s.partition("-")
        if stem.startswith(s + "_") or (
                dash and stem.startswith(subj + "_") and stem.endswith("-" + suffix)):
            hits.append(c)
    if hits:
        return max(hits, key=lambda c: len(c.stem))
    if len(cands) == 1:
        return cands[0]
    listed = ", ".join(c.name for c in cands) or "none"
    raise InputFormatError(f"cannot tell which skeleton belongs to {amc.name} (found: {listed})",
                           path=amc, field="asf_path", expected="asf_path=... or one .asf file")


def _rate_from_name(amc: Path) -> float:
    m = re.match(r"^HDM_.*_(\d+)$", amc.stem)
    return float(m.group(1)) if m else DEFAULT_RATE_HZ


def read_amc_skeleton(amc_path: str | Path, *, asf_path: str | Path | None = None,
                      rate_hz: float | None = None,
                      length_unit_m: float = INCH_M) -> SkeletonMotion:
    """All bone poses of an AMC take (lab frame z-up, m). ``rate_hz`` defaults to the HDM05
    file-name suffix (``_120``) or 120 Hz."""
    amc = Path(amc_path)
    asf = find_asf(amc) if asf_path is None else Path(asf_path)
    skel = read_asf(asf, length_unit_m=length_unit_m)
    motion = parse_amc(_read_text(amc), skel, path=amc)
    hz = _rate_from_name(amc) if rate_hz is None else float(rate_hz)
    if not hz > 0:
        raise ValueError(f"rate_hz: expected > 0 Hz, got {rate_hz!r}")
    return forward_kinematics(skel, motion, rate=hz, source=f"{amc} + {asf.name}")


def skeleton_trajectory(sm: SkeletonMotion, *, side: Side = "right",
                        trial: str = "") -> Trajectory:
    """The humerus (and thorax) :class:`Trajectory` of one arm of a skeleton motion."""
    hum = _side_bone(sm.skeleton, side, "humerus")
    length = sm.skeleton.bones[hum].length * sm.skeleton.metres_per_unit
    subject = Path(sm.skeleton.path).stem if sm.skeleton.path else sm.skeleton.name
    return Trajectory(times=sm.times, T_lab_humerus=sm.T_lab_humerus(side),
                      T_lab_thorax=sm.T_lab_thorax(), humerus_length=float(length) or None,
                      side=side, subject=subject, trial=trial, source=sm.source)


def read_amc_trajectory(amc_path: str | Path, *, side: Side = "right",
                        asf_path: str | Path | None = None,
                        rate_hz: float | None = None) -> Trajectory:
    """Humerus and ISB thorax poses of an ASF/AMC take in the z-up lab frame (m, s).

    Humerus origin at the shoulder joint, z proximal along the bone, y anterior (elbow flexion
    direction), x = y × z; ``humerus_length`` is the bone length. See the module docstring.
    """
    sm = read_amc_skeleton(amc_path, asf_path=asf_path, rate_hz=rate_hz)
    return skeleton_trajectory(sm, side=side, trial=Path(amc_path).stem)
