"""Independent re-check of the clearances: pinocchio's GeometryModel with coal (hpp-fcl).

The same shapes as :class:`humrep_lab.cell.clearance.Scene` — capsules (coal ``Capsule``,
axis along its local z, or a ``Sphere`` for a zero-length segment) attached to the pinocchio
joints of the bundled URDF, the floor as a coal ``Halfspace`` and the boxes as coal ``Box`` on
the universe — and the same check list, evaluated by ``pinocchio.computeDistances``. Used to
re-check a final plan and, in tests, to hold the compiled distances to 1e-6 m.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.cell.clearance import BOX, CAPSULE, PLANE, Scene
from humrep_lab.cell.links import TOOL0
from humrep_lab.robot.model import RobotModel, m20ia

Array = NDArray[np.float64]


def _rotation_z_to(v: Array) -> Array:
    """A rotation whose z axis is the unit vector v."""
    z = v / np.linalg.norm(v)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class CoalScene:
    """A pinocchio model + geometry model of a :class:`Scene` (one per scene; not shared
    between threads: it holds pinocchio's data)."""

    def __init__(self, scene: Scene, model: RobotModel | None = None) -> None:
        import coal
        import pinocchio as pin

        model = model or m20ia()
        self._pin = pin
        self.model = pin.buildModelFromXML(model.urdf)
        self.data = self.model.createData()
        gm = pin.GeometryModel()
        # body k (link_k) is pinocchio joint k; tool0 is on joint 6, base_link the universe
        T_tool = pin.SE3(model.chain.T_last_tool[:3, :3].copy(),
                         model.chain.T_last_tool[:3, 3].copy())
        ids = []
        for c, name in enumerate(scene.capsule_names):
            body = int(scene.cap_body[c])
            joint = 6 if body == TOOL0 else body
            a, b = scene.cap_p[c]
            r = float(scene.cap_r[c])
            length = float(np.linalg.norm(b - a))
            if length > 1e-12:
                shape = coal.Capsule(r, length)            # coal takes the full length
                R = _rotation_z_to(b - a)
            else:
                shape = coal.Sphere(r)
                R = np.eye(3)
            M = pin.SE3(R, 0.5 * (a + b))
            if body == TOOL0:
                M = T_tool * M
            obj = pin.GeometryObject(f"{c}:{name}", joint, M, shape)
            ids.append(gm.addGeometryObject(obj))
        plane_ids = []
        for p, name in enumerate(scene.plane_names):
            n, d = scene.planes[p, :3], float(scene.planes[p, 3])
            obj = pin.GeometryObject(f"plane:{name}", 0, pin.SE3.Identity(),
                                     coal.Halfspace(n.copy(), d))
            plane_ids.append(gm.addGeometryObject(obj))
        box_ids = []
        for k, name in enumerate(scene.box_names):
            T_box_bl = np.eye(4)
            T_box_bl[:3] = scene.boxes[k, :12].reshape(3, 4)
            T = np.linalg.inv(T_box_bl)
            size = 2.0 * scene.boxes[k, 12:15]
            obj = pin.GeometryObject(f"box:{name}", 0, pin.SE3(T[:3, :3].copy(),
                                                              T[:3, 3].copy()),
                                     coal.Box(*size))
            box_ids.append(gm.addGeometryObject(obj))
        for kind, a, b in scene.checks:
            other = (plane_ids[b] if kind == PLANE else box_ids[b] if kind == BOX
                     else ids[b])
            assert kind in (PLANE, BOX, CAPSULE)
            gm.addCollisionPair(pin.CollisionPair(ids[a], other))
        self.geometry = gm
        self.geometry_data = pin.GeometryData(gm)
        for req in self.geometry_data.distanceRequests:
            req.gjk_tolerance = 1e-10
            req.epa_tolerance = 1e-10

    def distances(self, q: ArrayLike) -> Array:
        """Signed distance (N, K) m of every check of the scene at joints q (N, 6)."""
        pin = self._pin
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.empty((len(q), len(self.geometry.collisionPairs)))
        for i, qi in enumerate(q):
            pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data, qi)
            out[i] = [r.min_distance for r in self.geometry_data.distanceResults]
        return out


def coal_clearance(scene: Scene, q: ArrayLike, model: RobotModel | None = None) -> Array:
    """The smallest check distance per frame (N,) m, computed by pinocchio + coal."""
    return CoalScene(scene, model).distances(q).min(axis=1)
