"""Tiny real-data fixtures built on the fly (no downloads): PartNet-Mobility, ShapeNet, files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh


def l_shape() -> trimesh.Trimesh:
    """A concave L-shaped solid (needs a real convex decomposition)."""
    a = trimesh.creation.box((0.2, 0.05, 0.05))
    b = trimesh.creation.box((0.05, 0.05, 0.2))
    b.apply_translation((0.075, 0, 0.1))
    return trimesh.boolean.union([a, b], engine="manifold")


def write_partnet_cabinet(folder: Path) -> Path:
    """A PartNet-Mobility style cabinet: base -> body (fixed), drawer (slider), door (hinge).

    Like real PartNet-Mobility models the front faces -x and meshes sit in textured_objs/.
    """
    folder = Path(folder)
    (folder / "textured_objs").mkdir(parents=True, exist_ok=True)
    body = trimesh.creation.box((0.4, 0.5, 0.6))
    body.apply_translation((0, 0, 0.3))
    body.export(folder / "textured_objs" / "body.obj")
    drawer = trimesh.creation.box((0.3, 0.4, 0.1))
    drawer.apply_translation((-0.05, 0, 0.45))
    drawer.export(folder / "textured_objs" / "drawer.obj")
    door = trimesh.creation.box((0.02, 0.45, 0.3))
    door.apply_translation((-0.21, 0, 0.2))
    door.export(folder / "textured_objs" / "door.obj")
    def link(name, obj, offset="0 0 0"):
        # as in PartNet-Mobility, meshes are in object coordinates: the visual origin undoes the joint's
        geo = f'<origin xyz="{offset}"/><geometry><mesh filename="textured_objs/{obj}"/></geometry>'
        return f'<link name="{name}"><visual>{geo}</visual><collision>{geo}</collision></link>'

    urdf = ('<?xml version="1.0"?><robot name="cab"><link name="base"/>' + link("link_0", "body.obj")
            + link("link_1", "drawer.obj") + link("link_2", "door.obj", "0.22 -0.225 0")
            + '<joint name="joint_0" type="fixed"><parent link="base"/><child link="link_0"/></joint>'
            '<joint name="joint_1" type="prismatic"><parent link="link_0"/><child link="link_1"/>'
            '<axis xyz="-1 0 0"/><limit lower="0" upper="0.25"/></joint>'
            '<joint name="joint_2" type="revolute"><origin xyz="-0.22 0.225 0"/><parent link="link_0"/>'
            '<child link="link_2"/><axis xyz="0 0 -1"/><limit lower="0" upper="1.5"/></joint></robot>')
    (folder / "mobility.urdf").write_text(urdf)
    (folder / "meta.json").write_text(json.dumps({"model_cat": "StorageFurniture", "anno_id": "1"}))
    (folder / "semantics.txt").write_text("link_0 static body\nlink_1 slider drawer\nlink_2 hinge door\n")
    return folder


def write_shapenet_can(root: Path, model_id: str = "f1e439307b834015770a0ff1161fa15a") -> Path:
    """A ShapeNetCore v2 style can: +y up, box diagonal 1, under synset 02946921 (convex, so
    no decomposition is needed and the test stays fast)."""
    folder = Path(root) / "02946921" / model_id
    (folder / "models").mkdir(parents=True, exist_ok=True)
    can = trimesh.creation.cylinder(0.033, 0.12, sections=24)
    can.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))   # z-up -> y-up
    can.apply_scale(1.0 / np.linalg.norm(can.extents))
    can.export(folder / "models" / "model_normalized.obj")
    return folder


def write_l_shape(path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    l_shape().export(path)
    return path
