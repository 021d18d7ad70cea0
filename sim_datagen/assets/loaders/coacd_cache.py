"""Convex decomposition of concave real meshes (coacd), computed once and cached on disk.

The cache key is the sha256 of the mesh file's bytes plus the decomposition settings, so
a file is decomposed once per machine however often it is loaded, and a changed file is
decomposed again.  Meshes that are already (nearly) convex skip coacd.  Cache entries are
``<cache_dir>/coacd/<key>.npz`` (vertices and faces of every piece, in the file's own
frame and units), written atomically.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import trimesh

#: coacd concavity threshold (smaller: more, tighter pieces).
THRESHOLD = 0.08
MAX_PARTS = 32
#: A mesh whose volume is at least this fraction of its hull's counts as convex.
CONVEX_RATIO = 0.97


def file_digest(path) -> str:
    """sha256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_mesh(path) -> trimesh.Trimesh:
    """Any mesh file trimesh reads (obj, stl, ply, glb, off, ...) as one Trimesh."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    mesh = trimesh.load(str(path), force="mesh", process=True)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{path} holds no triangles")
    return mesh


def is_nearly_convex(mesh: trimesh.Trimesh) -> bool:
    """True when the mesh is watertight and fills >= CONVEX_RATIO of its convex hull."""
    if not mesh.is_watertight:
        return False
    hull_volume = mesh.convex_hull.volume
    return hull_volume > 0 and abs(mesh.volume) >= CONVEX_RATIO * hull_volume


def decompose(mesh: trimesh.Trimesh, threshold: float = THRESHOLD, max_parts: int = MAX_PARTS,
              seed: int = 0) -> list[trimesh.Trimesh]:
    """Convex pieces of ``mesh`` (same frame): itself if nearly convex, else coacd's parts."""
    if is_nearly_convex(mesh):
        return [mesh.convex_hull]
    import coacd
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)),
                            threshold=threshold, max_convex_hull=max_parts, seed=seed)
    return [trimesh.Trimesh(v, f, process=True).convex_hull for v, f in parts]


def cached_convex_parts(path, cache_dir, threshold: float = THRESHOLD,
                        max_parts: int = MAX_PARTS) -> list[trimesh.Trimesh]:
    """Convex pieces of the mesh file ``path``, from the cache when present."""
    key = hashlib.sha256(f"{file_digest(path)}/{threshold}/{max_parts}/v1".encode()).hexdigest()
    cache = Path(cache_dir) / "coacd" / f"{key}.npz"
    if cache.is_file():
        data = np.load(cache)
        verts, faces, vo, fo = data["vertices"], data["faces"], data["vertex_offsets"], data["face_offsets"]
        return [trimesh.Trimesh(verts[vo[k]:vo[k + 1]], faces[fo[k]:fo[k + 1]], process=False)
                for k in range(len(vo) - 1)]
    parts = decompose(load_mesh(path), threshold, max_parts)
    cache.parent.mkdir(parents=True, exist_ok=True)
    vo = np.cumsum([0] + [len(p.vertices) for p in parts])
    fo = np.cumsum([0] + [len(p.faces) for p in parts])
    tmp = cache.with_name(f".{cache.stem}.{os.getpid()}.tmp.npz")
    np.savez(tmp, vertices=np.concatenate([p.vertices for p in parts]),
             faces=np.concatenate([p.faces for p in parts]), vertex_offsets=vo, face_offsets=fo)
    os.replace(tmp, cache)
    return parts
