"""Items from real meshes (ShapeNet models, user mesh files, single-body URDFs).

Visual = the mesh in the object frame (z up, bottom at 0, footprint centred, scaled to the
category's size range unless a size is given); collision = the mesh file's cached convex
decomposition, transformed the same way.
"""

from __future__ import annotations

from pathlib import Path

from ..asset import Asset
from ..seeding import instance_rng
from ..size_ranges import largest_dimension_range
from .coacd_cache import cached_convex_parts, load_mesh
from .frames import normalizing_transform, orientation

DEFAULT_DENSITY = 500.0


def target_size(category: str, index: int, seed: int, size: float | None) -> float:
    """The largest box side (m) a real asset is scaled to: ``size`` or a draw from the range."""
    if size is not None:
        if size <= 0:
            raise ValueError(f"size must be > 0, got {size}")
        return float(size)
    lo, hi = largest_dimension_range(category)
    return float(instance_rng(category, index, seed).uniform(lo, hi))


def item_from_mesh_file(path, category: str, index: int, seed: int, source: str, cache_dir,
                        up: str = "z", front: str = "+x", size: float | None = None,
                        keep_units: bool = False, density: float = DEFAULT_DENSITY) -> Asset:
    """An item :class:`Asset` from one mesh file (see module doc)."""
    path = Path(path)
    mesh = load_mesh(path)
    largest = None if keep_units else target_size(category, index, seed, size)
    T, scale = normalizing_transform(mesh.vertices, orientation(up, front), largest)
    visual = mesh.copy()
    visual.apply_scale(scale)
    visual.apply_transform(T)
    parts = []
    for p in cached_convex_parts(path, cache_dir):
        q = p.copy()
        q.apply_scale(scale)
        q.apply_transform(T)
        parts.append(q)
    return Asset(category, int(index), int(seed), source, "item", density=float(density), visual_mesh=visual,
                 collision_parts=parts, cache_dir=Path(cache_dir),
                 meta={"file": str(path), "scale": scale, "watertight": bool(visual.is_watertight),
                       "up": up, "front": front})


def write_merged_mesh(mesh, cache_dir, stem: str) -> Path:
    """Write a merged mesh (e.g. a URDF's visuals) as an OBJ in the cache; returns its path."""
    from ..urdf_writer import _write_atomic, link_obj_bytes
    out = Path(cache_dir) / "merged" / f"{stem}.obj"
    _write_atomic(out, link_obj_bytes([mesh]))
    return out
