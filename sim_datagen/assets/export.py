"""Write an asset's files for use elsewhere: meshes, URDF(s) and a JSON description.

Items: ``<name>/visual.obj``, ``collision_<k>.obj`` (one convex piece each), ``<name>.urdf``
(one link) and ``asset.json``.  Articulated: the full and collision-only URDFs with
``meshes/<link>.obj`` and ``asset.json`` (parts, joints, up-facing surfaces).
All files are deterministic: the same asset gives byte-identical files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .urdf_writer import _f, _write_atomic, link_obj_bytes


def describe(asset) -> dict:
    """JSON-able description of an asset (no geometry)."""
    out = {"name": asset.name, "category": asset.category, "index": asset.index, "seed": asset.seed,
           "source": asset.source, "kind": asset.kind, "split": asset.split, "density": asset.density,
           "size": [round(float(v), 6) for v in asset.size], "meta": _jsonable(asset.meta)}
    if asset.kind == "item":
        out["mass"] = round(asset.mass, 6)
        out["collision_parts"] = len(asset.collision_parts)
    else:
        out["parts"] = [{"link": p.link, "joint": p.joint, "role": p.role, "joint_type": p.joint_type,
                         "limits": [round(float(v), 6) for v in p.limits], "closed_qpos": p.closed_qpos,
                         "up_surfaces": [{"z": round(u.z, 6), "lo": [round(v, 6) for v in u.lo],
                                          "hi": [round(v, 6) for v in u.hi], "clearance": round(u.clearance, 6)}
                                         for u in p.up_surfaces]} for p in asset.parts]
    return out


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return round(float(value), 6)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def item_urdf_text(asset, parts: int) -> str:
    """One-link URDF of an item (visual.obj, collision_<k>.obj), mass from density."""
    mesh = asset.visual_mesh
    lines = ['<?xml version="1.0"?>', f'<robot name="{asset.name}">', f'  <link name="{asset.category}">',
             f'    <inertial><origin xyz="{_f(mesh.center_mass)}" rpy="0 0 0"/><mass value="{asset.mass:.6g}"/>'
             f'<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>',
             '    <visual><geometry><mesh filename="visual.obj"/></geometry></visual>']
    lines += [f'    <collision><geometry><mesh filename="collision_{k:02d}.obj"/></geometry></collision>'
              for k in range(parts)]
    lines += ["  </link>", "</robot>"]
    return "\n".join(lines) + "\n"


def export_asset(asset, out_dir) -> Path:
    """Write the asset's files into ``out_dir/<asset.name>/``; returns that folder."""
    folder = Path(out_dir) / asset.name
    if asset.kind == "item":
        _write_atomic(folder / "visual.obj", link_obj_bytes([asset.visual_mesh]))
        for k, part in enumerate(asset.collision_parts):
            _write_atomic(folder / f"collision_{k:02d}.obj", link_obj_bytes([part]))
        _write_atomic(folder / f"{asset.name}.urdf", item_urdf_text(asset, len(asset.collision_parts)).encode())
    else:
        from .urdf_writer import write_urdf
        write_urdf(asset.spec, folder, asset.name, asset.density, collision_only=False)
        write_urdf(asset.spec, folder, asset.name, asset.density, collision_only=True)
    text = json.dumps(describe(asset), indent=2, sort_keys=True) + "\n"
    _write_atomic(folder / "asset.json", text.encode())
    return folder
