"""Any URDF or mesh file with a category given by the user.

* URDF + heavy category: articulated asset (joints from the file).
* URDF + item category: rigid item from the merged visual at the closed pose.
* mesh file (obj, stl, ply, glb, off, ...) + item category: rigid item.
* mesh file + heavy category: a fixed single-link articulated asset (no joints), its
  collision the mesh's cached convex pieces; useful as a scene object for placement.
"""

from __future__ import annotations

from pathlib import Path

from o2o_core.categories import check_category, is_heavy

from ..urdf_writer import _write_atomic
from .coacd_cache import file_digest
from .real_articulated import articulated_from_urdf
from .real_items import item_from_mesh_file, write_merged_mesh
from .urdf_model import merged_visual, parse_urdf

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off", ".dae")


def heavy_from_mesh_file(path, category, index, seed, source, cache_dir, up="z", front="+x", size=None,
                         keep_units=False):
    """A one-link URDF around a mesh file, loaded as an articulated asset without joints."""
    path = Path(path).resolve()
    urdf = Path(cache_dir) / "single_link" / f"{file_digest(path)[:16]}.urdf"
    text = ('<?xml version="1.0"?>\n<robot name="single">\n  <link name="body">\n'
            f'    <visual><geometry><mesh filename="{path}"/></geometry></visual>\n'
            f'    <collision><geometry><mesh filename="{path}"/></geometry></collision>\n'
            '  </link>\n</robot>\n')
    _write_atomic(urdf, text.encode())
    return articulated_from_urdf(urdf, category, index, seed, source, cache_dir, up=up, front=front,
                                 size=size, keep_units=keep_units)


def load_file(path, category: str, index: int, seed: int, cache_dir, up: str = "z", front: str = "+x",
              size: float | None = None, keep_units: bool = False):
    """An :class:`~sim_datagen.assets.Asset` from a URDF or mesh file of ``category``."""
    path = Path(path)
    check_category(category)
    if not path.is_file():
        raise FileNotFoundError(f"asset file not found: {path}")
    suffix = path.suffix.lower()
    kw = dict(up=up, front=front, size=size, keep_units=keep_units)
    if suffix == ".urdf":
        if is_heavy(category):
            return articulated_from_urdf(path, category, index, seed, "file", cache_dir, **kw)
        model = parse_urdf(path)
        closed = {j.name: j.limits[0] for j in model.movable_joints()}
        merged = write_merged_mesh(merged_visual(model, closed), cache_dir, f"urdf-{file_digest(path)[:16]}")
        return item_from_mesh_file(merged, category, index, seed, "file", cache_dir, **kw)
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"{path}: unsupported file type {suffix!r}; expected .urdf or one of {MESH_SUFFIXES}")
    if is_heavy(category):
        return heavy_from_mesh_file(path, category, index, seed, "file", cache_dir, **kw)
    return item_from_mesh_file(path, category, index, seed, "file", cache_dir, **kw)
