"""Mesh files of the acting object -> its complete point cloud (surface samples).

A robot usually knows what it holds as a CAD mesh.  :class:`MeshSurface` reads a mesh file
with trimesh (``.obj .stl .ply .glb .gltf .off``; a multi-part scene is merged with its
node transforms applied), poses it, and samples its surface area-weighted
(``o2o_core.geometry.surface``) with a seeded generator, so a mesh always gives the same cloud.

Pose convention (the node's ``object_mesh_scale`` / ``object_mesh_frame``, ``o2o predict
--object-scale / --object-frame``): a vertex v of the file becomes ``R (s v) + t`` with
s the scale (e.g. 0.001 for a mesh in millimetres) and (t, R) = x y z roll pitch yaw
(``o2o_core.geometry.frames``), the mesh's pose in the *object frame*: the frame an acting-object
cloud would be given in (held as it will be used; the same orientation convention as the
scene).  The translation does not change the prediction (object clouds are centred).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from o2o_core.geometry.frames import transform_from_xyz_rpy
from o2o_core.geometry.surface import SurfaceSampler

#: File endings trimesh reads here without extra packages.
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
#: Seed of the surface samples unless the caller gives one.
DEFAULT_SEED = 0


def read_mesh_triangles(path: str | Path) -> np.ndarray:
    """[F, 3, 3] float64 triangles of a mesh file (its own units and frame).

    Raises FileNotFoundError (no such file) or ValueError (unsupported ending, unreadable
    file, no faces, NaN/inf vertices) with a message naming the file and the problem.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"no such mesh file: {path}")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"{path}: unsupported mesh file ending {path.suffix!r}; "
                         f"use one of {', '.join(MESH_SUFFIXES)}")
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds on a broken file
        raise ValueError(f"{path}: cannot read the mesh ({type(exc).__name__}: {exc})") from None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    if faces.ndim != 2 or len(faces) == 0:
        raise ValueError(f"{path}: the file has no triangles (a point cloud or an empty mesh?)")
    tris = np.asarray(mesh.vertices, dtype=np.float64)[faces]
    if not np.isfinite(tris).all():
        raise ValueError(f"{path}: the mesh has NaN/inf vertices")
    return tris


class MeshSurface:
    """A posed mesh ready to be sampled as the acting object's cloud.

    Args:
        path: mesh file (see :data:`MESH_SUFFIXES`).
        scale: s > 0 applied to the vertices first.
        frame: x y z roll pitch yaw (m, rad) of the mesh in the object frame (module docstring).

    Attributes:
        key: (resolved path, file mtime, scale, frame) - equal keys give equal clouds.
        sampler: the :class:`~o2o_core.geometry.surface.SurfaceSampler` of the posed triangles.

    Raises FileNotFoundError / ValueError (see :func:`read_mesh_triangles`; also a scale
    that is not a positive finite number, a frame that is not 6 finite numbers, or a mesh
    of zero area).
    """

    def __init__(self, path: str | Path, scale: float = 1.0,
                 frame: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)):
        scale = float(scale)
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"mesh scale must be a positive number, got {scale}")
        pose = transform_from_xyz_rpy(frame)
        path = Path(path).expanduser()
        tris = read_mesh_triangles(path) * scale
        tris = tris @ pose[:3, :3].T + pose[:3, 3]
        try:
            self.sampler = SurfaceSampler(tris)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
        self.path = path
        self.key = (str(path.resolve()), path.stat().st_mtime_ns, scale, tuple(float(v) for v in frame))

    @property
    def size(self) -> np.ndarray:
        """[3] axis-aligned box size of the posed mesh (m)."""
        pts = self.sampler.triangles.reshape(-1, 3)
        return pts.max(axis=0) - pts.min(axis=0)

    def cloud(self, count: int, seed: int = DEFAULT_SEED) -> np.ndarray:
        """[count, 3] float32 surface samples in the object frame (seeded: same seed, same points)."""
        return self.sampler.sample(count, np.random.default_rng(seed)).astype(np.float32)


def mesh_cloud(path: str | Path, count: int, scale: float = 1.0,
               frame: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
               seed: int = DEFAULT_SEED) -> np.ndarray:
    """[count, 3] float32 surface samples of a mesh file, posed (one-call :class:`MeshSurface`)."""
    return MeshSurface(path, scale, frame).cloud(count, seed)
