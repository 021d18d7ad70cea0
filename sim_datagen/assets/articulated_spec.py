"""Description of an articulated heavy object: box-part links, joints, semantics.

Frames: the root link (``body``) frame is the object frame: z up, x points out of the
object's **front** (where drawers pull out and doors swing), bottom at z = 0, footprint
centred on x = y = 0.  Every other link's frame is its joint origin, axis-aligned with its
parent's frame at the closed position (qpos = ``closed_qpos``).  Boxes are axis-aligned in
their link frame.  A prismatic joint moves its child along ``axis``; a revolute joint
turns it about ``axis`` through the joint origin (right-hand rule).

One spec feeds both the SAPIEN builder (:mod:`sim_datagen.physics.loading`) and the URDF
writer (:mod:`sim_datagen.assets.urdf_writer`), so the two always agree.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

ROLES = ("body", "drawer", "door", "shelf")


@dataclass(frozen=True)
class BoxShape:
    """An axis-aligned box: ``center`` [3] and full ``size`` [3] in its link frame (metres)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]

    def mesh(self) -> trimesh.Trimesh:
        """The box as a watertight trimesh in the link frame."""
        return trimesh.creation.box(extents=self.size,
                                    transform=trimesh.transformations.translation_matrix(self.center))

    def scaled(self, s: float) -> BoxShape:
        return BoxShape(tuple(float(c) * s for c in self.center), tuple(float(v) * s for v in self.size))


@dataclass(frozen=True)
class UpSurface:
    """An up-facing rectangle of a link where things can rest (fitting targets).

    ``z``: height of the surface in the link frame; ``lo``/``hi``: [2] x/y corners in the
    link frame; ``clearance``: free height above it when everything is closed (metres).
    """

    z: float
    lo: tuple[float, float]
    hi: tuple[float, float]
    clearance: float

    def scaled(self, s: float) -> UpSurface:
        return UpSurface(self.z * s, (self.lo[0] * s, self.lo[1] * s), (self.hi[0] * s, self.hi[1] * s),
                         self.clearance * s)


@dataclass
class LinkSpec:
    """One rigid link: collision boxes, optional separate visual meshes, semantics."""

    name: str
    role: str
    boxes: list[BoxShape]
    visuals: list[trimesh.Trimesh] | None = None     # None: the boxes are the visual too
    up_surfaces: list[UpSurface] = field(default_factory=list)
    _box_meshes: tuple | None = field(default=None, repr=False, compare=False)

    def visual_meshes(self) -> list[trimesh.Trimesh]:
        """Visual meshes in the link frame (what a camera sees); built once, then shared."""
        if self.visuals is not None:
            return list(self.visuals)
        key = tuple(self.boxes)
        if self._box_meshes is None or self._box_meshes[0] != key:
            self._box_meshes = (key, [b.mesh() for b in self.boxes])
        return list(self._box_meshes[1])


@dataclass(frozen=True)
class JointSpec:
    """A joint from ``parent`` to ``child``; ``origin`` [3] is the child frame in the parent frame."""

    name: str
    joint_type: str                       # 'prismatic' | 'revolute' | 'fixed'
    parent: str
    child: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    limits: tuple[float, float] = (0.0, 0.0)
    closed_qpos: float = 0.0


@dataclass
class ArticulatedSpec:
    """All links (``links[0]`` is the fixed root ``body``) and the joints connecting them."""

    links: list[LinkSpec]
    joints: list[JointSpec]

    def link(self, name: str) -> LinkSpec:
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(name)

    def joint_of(self, link_name: str) -> JointSpec | None:
        for joint in self.joints:
            if joint.child == link_name:
                return joint
        return None

    def movable_joints(self) -> list[JointSpec]:
        return [j for j in self.joints if j.joint_type != "fixed"]

    def scaled(self, s: float) -> ArticulatedSpec:
        """Uniformly scaled copy (prismatic limits scale too, revolute limits do not)."""
        if s == 1.0:
            return self
        links = [LinkSpec(l.name, l.role, [b.scaled(s) for b in l.boxes],
                          None if l.visuals is None else [m.copy().apply_scale(s) for m in l.visuals],
                          [u.scaled(s) for u in l.up_surfaces]) for l in self.links]
        joints = []
        for j in self.joints:
            lim = j.limits if j.joint_type != "prismatic" else (j.limits[0] * s, j.limits[1] * s)
            closed = j.closed_qpos * s if j.joint_type == "prismatic" else j.closed_qpos
            joints.append(JointSpec(j.name, j.joint_type, j.parent, j.child,
                                    tuple(float(o) * s for o in j.origin), j.axis, lim, closed))
        return ArticulatedSpec(links, joints)

    def bounds(self) -> np.ndarray:
        """[2, 3] axis-aligned bounds of all links at the closed pose (object frame)."""
        offsets = self.link_offsets()
        pts = []
        for link in self.links:
            off = offsets[link.name]
            for b in link.boxes:
                c, h = np.asarray(b.center) + off, np.asarray(b.size) / 2
                pts += [c - h, c + h]
        pts = np.array(pts)
        return np.stack([pts.min(0), pts.max(0)])

    def open_qpos(self, fraction: float) -> dict[str, float]:
        """Joint name -> lo + fraction * (hi - lo) for every movable joint."""
        return {j.name: float(j.limits[0] + fraction * (j.limits[1] - j.limits[0]))
                for j in self.movable_joints()}

    def link_transforms(self, qpos: dict[str, float] | None = None) -> dict[str, np.ndarray]:
        """Forward kinematics: link name -> [4, 4] link frame in the object frame.

        ``qpos`` maps joint names to positions (missing joints: their closed position).
        Same convention as the SAPIEN loader: the child frame sits at ``origin`` in the
        parent, translated by q * axis (prismatic) or turned by q about axis (revolute).
        """
        import trimesh.transformations as tf
        qpos = qpos or {}
        out = {self.links[0].name: np.eye(4)}
        pending = list(self.joints)
        while pending:
            rest = []
            for j in pending:
                if j.parent not in out:
                    rest.append(j)
                    continue
                q = float(qpos.get(j.name, j.closed_qpos))
                local = tf.translation_matrix(j.origin)
                if j.joint_type == "prismatic":
                    local = local @ tf.translation_matrix(np.asarray(j.axis, float) * q)
                elif j.joint_type == "revolute":
                    local = local @ tf.rotation_matrix(q, j.axis)
                out[j.child] = out[j.parent] @ local
            if len(rest) == len(pending):
                raise ValueError(f"joints with unknown parents: {[j.name for j in rest]}")
            pending = rest
        return out

    def link_offsets(self) -> dict[str, np.ndarray]:
        """Each link frame's origin in the object frame at the closed pose (translations only)."""
        out = {self.links[0].name: np.zeros(3)}
        pending = list(self.joints)
        while pending:
            rest = []
            for j in pending:
                if j.parent in out:
                    out[j.child] = out[j.parent] + np.asarray(j.origin, float)
                else:
                    rest.append(j)
            if len(rest) == len(pending):
                raise ValueError(f"joints with unknown parents: {[j.name for j in rest]}")
            pending = rest
        return out
