"""A small URDF reader/rewriter for real articulated data (PartNet-Mobility, user URDFs).

Reads links (visual and collision geometry with their origins) and joints; computes
forward kinematics at a joint configuration; writes the **collision-only** variant SAPIEN
can load without a Vulkan device, with every concave collision mesh replaced by its
cached convex decomposition (:mod:`coacd_cache`).  Mesh paths are resolved relative to
the URDF's folder.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
import trimesh.transformations as tf

from .coacd_cache import cached_convex_parts, file_digest, load_mesh

#: Name of the link added above a joint-less URDF's only link.
EMPTY_ROOT = "o2o_root"


def _origin(elem) -> np.ndarray:
    """4x4 of a URDF ``<origin xyz rpy>`` child of ``elem`` (identity when absent)."""
    o = elem.find("origin") if elem is not None else None
    if o is None:
        return np.eye(4)
    xyz = [float(v) for v in o.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
    T = tf.euler_matrix(*rpy, axes="sxyz")
    T[:3, 3] = xyz
    return T


@dataclass
class Geometry:
    """One visual/collision element: a mesh file (with scale) or a primitive box."""

    origin: np.ndarray
    mesh_file: Path | None = None
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    box_size: np.ndarray | None = None

    def mesh(self) -> trimesh.Trimesh | None:
        """The geometry as a trimesh in the link frame (None for unsupported primitives)."""
        if self.mesh_file is not None:
            m = load_mesh(self.mesh_file).copy()
            m.apply_scale(self.scale)
        elif self.box_size is not None:
            m = trimesh.creation.box(extents=self.box_size)
        else:
            return None
        m.apply_transform(self.origin)
        return m


@dataclass
class UrdfJoint:
    name: str
    joint_type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    limits: tuple[float, float]


@dataclass
class UrdfModel:
    path: Path
    links: dict[str, dict[str, list[Geometry]]]
    joints: list[UrdfJoint]

    @property
    def root(self) -> str:
        children = {j.child for j in self.joints}
        roots = [name for name in self.links if name not in children]
        if len(roots) != 1:
            raise ValueError(f"{self.path}: expected one root link, found {roots}")
        return roots[0]

    def movable_joints(self) -> list[UrdfJoint]:
        return [j for j in self.joints if j.joint_type in ("prismatic", "revolute", "continuous")]

    def link_meshes(self, kind: str = "visual") -> dict[str, list[trimesh.Trimesh]]:
        """Meshes per link in the link frame (``kind`` 'visual' or 'collision')."""
        out = {}
        for name, geo in self.links.items():
            out[name] = [m for m in (g.mesh() for g in geo[kind]) if m is not None]
        return out

    def link_transforms(self, qpos: dict[str, float] | None = None) -> dict[str, np.ndarray]:
        """Forward kinematics: link -> [4, 4] in the root frame (missing joints at 0)."""
        qpos = qpos or {}
        out = {self.root: np.eye(4)}
        pending = list(self.joints)
        while pending:
            rest = [j for j in pending if j.parent not in out]
            for j in pending:
                if j.parent in out:
                    q = float(qpos.get(j.name, 0.0))
                    motion = np.eye(4)
                    if j.joint_type == "prismatic":
                        motion = tf.translation_matrix(j.axis * q)
                    elif j.joint_type in ("revolute", "continuous"):
                        motion = tf.rotation_matrix(q, j.axis)
                    out[j.child] = out[j.parent] @ j.origin @ motion
            if len(rest) == len(pending):
                raise ValueError(f"{self.path}: joints with unknown parents: {[j.name for j in rest]}")
            pending = rest
        return out


def _geometry(elem, base: Path) -> Geometry | None:
    g = elem.find("geometry")
    if g is None:
        return None
    origin = _origin(elem)
    mesh = g.find("mesh")
    if mesh is not None:
        filename = mesh.get("filename", "")
        filename = filename[len("package://"):] if filename.startswith("package://") else filename
        scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
        return Geometry(origin, (base / filename).resolve(), scale)
    bx = g.find("box")
    if bx is not None:
        return Geometry(origin, box_size=np.array([float(v) for v in bx.get("size").split()]))
    return Geometry(origin)


def parse_urdf(path) -> UrdfModel:
    """Read a URDF file (``ValueError`` for malformed XML or missing parts)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"URDF not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{path}: not valid XML ({exc})") from None
    base = path.parent
    links = {}
    for link in root.findall("link"):
        links[link.get("name")] = {
            kind: [g for g in (_geometry(e, base) for e in link.findall(kind)) if g is not None]
            for kind in ("visual", "collision")}
    joints = []
    for j in root.findall("joint"):
        limit = j.find("limit")
        lo = float(limit.get("lower", 0)) if limit is not None else 0.0
        hi = float(limit.get("upper", 0)) if limit is not None else 0.0
        axis_el = j.find("axis")
        axis = np.array([float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
        joints.append(UrdfJoint(j.get("name"), j.get("type"), j.find("parent").get("link"),
                                j.find("child").get("link"), _origin(j), axis / np.linalg.norm(axis), (lo, hi)))
    if not links:
        raise ValueError(f"{path}: no <link> elements")
    return UrdfModel(path, links, joints)


def write_collision_only(model: UrdfModel, out_path, cache_dir) -> Path:
    """Write the URDF without ``<visual>``; each mesh collision becomes its convex pieces.

    Piece OBJs go to ``<cache_dir>/coacd_obj/<digest>_<k>.obj`` and are referenced by
    absolute path.  Returns ``out_path``.
    """
    from ..urdf_writer import _write_atomic, link_obj_bytes
    tree = ET.parse(model.path)
    base = model.path.parent
    for link in tree.getroot().findall("link"):
        for vis in link.findall("visual"):
            link.remove(vis)
        for col in list(link.findall("collision")):
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue
            filename = mesh.get("filename", "")
            filename = filename[len("package://"):] if filename.startswith("package://") else filename
            src = (base / filename).resolve()
            parts = cached_convex_parts(src, cache_dir)
            link.remove(col)
            for k, part in enumerate(parts):
                obj = Path(cache_dir) / "coacd_obj" / f"{file_digest(src)[:24]}_{k:02d}.obj"
                _write_atomic(obj, link_obj_bytes([part]))
                new = ET.SubElement(link, "collision")
                o = col.find("origin")
                if o is not None:
                    new.append(o)
                geo = ET.SubElement(new, "geometry")
                m = ET.SubElement(geo, "mesh", {"filename": str(obj)})
                if mesh.get("scale"):
                    m.set("scale", mesh.get("scale"))
    if not model.joints:
        # SAPIEN loads a joint-less URDF as a plain actor; a fixed joint below an empty
        # root keeps it an articulation (fixed base, no dof) like every heavy object
        robot = tree.getroot()
        ET.SubElement(robot, "link", {"name": EMPTY_ROOT})
        joint = ET.SubElement(robot, "joint", {"name": f"{EMPTY_ROOT}_joint", "type": "fixed"})
        ET.SubElement(joint, "parent", {"link": EMPTY_ROOT})
        ET.SubElement(joint, "child", {"link": model.root})
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    data = ET.tostring(tree.getroot(), encoding="unicode").encode()
    _write_atomic(out_path, data)
    return out_path


def merged_visual(model: UrdfModel, qpos: dict[str, float] | None = None) -> trimesh.Trimesh:
    """All visual meshes at ``qpos`` in the root frame, concatenated into one mesh."""
    transforms = model.link_transforms(qpos)
    meshes = []
    for name, ms in model.link_meshes("visual").items():
        for m in ms:
            w = m.copy()
            w.apply_transform(transforms[name])
            meshes.append(w)
    if not meshes:
        raise ValueError(f"{model.path}: no visual meshes")
    return trimesh.util.concatenate(meshes)

