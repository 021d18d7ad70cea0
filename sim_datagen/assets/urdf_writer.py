"""Write an :class:`ArticulatedSpec` as URDF: a full variant and a collision-only variant.

Collision: one ``<box>`` per spec box.  Visual (full variant only): one OBJ per link in
``meshes/<link>.obj``.  Inertials are computed from the boxes at the asset's density
(uniform density, parallel-axis theorem).  Files are byte-identical for identical specs
(fixed float formatting, no time stamps) and are written atomically (temp file +
rename), so parallel workers may write the same asset.
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import trimesh

from .articulated_spec import ArticulatedSpec, BoxShape

DEFAULT_DENSITY = 600.0


def _f(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in np.atleast_1d(values))


def box_inertial(boxes: list[BoxShape], density: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass kg, centre of mass [3], inertia [3, 3] about the centre of mass) of solid boxes."""
    masses, centers, inertias = [], [], []
    for b in boxes:
        sx, sy, sz = b.size
        m = density * sx * sy * sz
        masses.append(m)
        centers.append(np.asarray(b.center, float))
        inertias.append(np.diag([m * (sy**2 + sz**2), m * (sx**2 + sz**2), m * (sx**2 + sy**2)]) / 12)
    total = float(sum(masses))
    if total <= 0:
        return 1e-3, np.zeros(3), np.eye(3) * 1e-6
    com = sum(m * c for m, c in zip(masses, centers)) / total
    I = np.zeros((3, 3))
    for m, c, Ic in zip(masses, centers, inertias):
        d = c - com
        I += Ic + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return total, com, I


def urdf_text(spec: ArticulatedSpec, name: str, density: float = DEFAULT_DENSITY,
              collision_only: bool = False) -> str:
    """The URDF document for ``spec`` (visual meshes referenced as ``meshes/<link>.obj``)."""
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(name)}>"]
    for link in spec.links:
        lines.append(f"  <link name={quoteattr(link.name)}>")
        mass, com, I = box_inertial(link.boxes, density)
        lines.append(f'    <inertial><origin xyz="{_f(com)}" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
                     f'<inertia ixx="{I[0,0]:.6g}" ixy="{I[0,1]:.6g}" ixz="{I[0,2]:.6g}" '
                     f'iyy="{I[1,1]:.6g}" iyz="{I[1,2]:.6g}" izz="{I[2,2]:.6g}"/></inertial>')
        if not collision_only:
            lines.append(f'    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry>'
                         f'<mesh filename="meshes/{link.name}.obj"/></geometry></visual>')
        for b in link.boxes:
            lines.append(f'    <collision><origin xyz="{_f(b.center)}" rpy="0 0 0"/>'
                         f'<geometry><box size="{_f(b.size)}"/></geometry></collision>')
        lines.append("  </link>")
    for j in spec.joints:
        lines.append(f"  <joint name={quoteattr(j.name)} type={quoteattr(j.joint_type)}>")
        lines.append(f"    <parent link={quoteattr(j.parent)}/><child link={quoteattr(j.child)}/>")
        lines.append(f'    <origin xyz="{_f(j.origin)}" rpy="0 0 0"/>')
        if j.joint_type != "fixed":
            lines.append(f'    <axis xyz="{_f(j.axis)}"/>')
            lines.append(f'    <limit lower="{j.limits[0]:.6g}" upper="{j.limits[1]:.6g}" effort="100" '
                         f'velocity="1"/>')
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and path.read_bytes() == data:
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def link_obj_bytes(meshes: list[trimesh.Trimesh]) -> bytes:
    """One OBJ of all ``meshes`` (concatenated), deterministic text."""
    merged = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(merged.vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(merged.faces)]
    return ("\n".join(lines) + "\n").encode()


def write_urdf(spec: ArticulatedSpec, folder: Path, name: str, density: float = DEFAULT_DENSITY,
               collision_only: bool = False) -> Path:
    """Write ``<folder>/<name>.urdf`` (or ``<name>_collision.urdf``) and, for the full
    variant, the link OBJs; returns the URDF path."""
    folder = Path(folder)
    if not collision_only:
        for link in spec.links:
            meshes = link.visual_meshes()
            if meshes:
                _write_atomic(folder / "meshes" / f"{link.name}.obj", link_obj_bytes(meshes))
    path = folder / (f"{name}_collision.urdf" if collision_only else f"{name}.urdf")
    _write_atomic(path, urdf_text(spec, name, density, collision_only).encode())
    return path
