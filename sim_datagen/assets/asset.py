"""The one asset interface shared by procedural and real-data sources.

An :class:`Asset` is either an **item** (a small dynamic object: one watertight visual
mesh plus convex collision pieces, uniform density) or an **articulated** heavy object
(fixed base; links of convex boxes or convex pieces, prismatic drawers / revolute doors,
semantics per link in :class:`PartInfo`).  Task environments never need to know where an
asset came from (``source``).

Object frame: z up, x = the object's front (articulated), bottom at z = 0, axis-aligned
box centred on x = y = 0 (items: the visual mesh's box).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from o2o_core.categories import check_category, shape_split

from .articulated_spec import ArticulatedSpec, UpSurface

SOURCES = ("procedural", "partnet", "shapenet", "file")


@dataclass(frozen=True)
class PartInfo:
    """Semantics of one link of an articulated asset.

    ``joint``/``joint_type`` are None for the root and for fixed links (shelves);
    ``limits`` are metres (prismatic) or radians (revolute); ``up_surfaces`` are in the
    link frame.
    """

    link: str
    joint: str | None
    role: str                              # 'body' | 'drawer' | 'door' | 'shelf'
    joint_type: str | None                 # 'prismatic' | 'revolute' | None
    limits: tuple[float, float] = (0.0, 0.0)
    closed_qpos: float = 0.0
    up_surfaces: tuple[UpSurface, ...] = ()


@dataclass
class Asset:
    """One instance of a category.  Build with :class:`~sim_datagen.assets.AssetLibrary`."""

    category: str
    index: int
    seed: int
    source: str
    kind: str                                        # 'item' | 'articulated'
    density: float = 500.0                           # kg/m^3
    # item fields
    visual_mesh: trimesh.Trimesh | None = None
    collision_parts: list[trimesh.Trimesh] = field(default_factory=list)
    # articulated fields
    spec: ArticulatedSpec | None = None
    cache_dir: Path | None = None
    meta: dict = field(default_factory=dict)
    # articulated assets from a user's URDF (no spec): filled by the loaders
    real_parts: list | None = None                   # list[PartInfo]
    real_link_meshes: dict | None = None             # link -> list[trimesh], link frame
    urdf_factory: object = None                      # callable(collision_only: bool) -> Path
    root_transform: np.ndarray | None = None         # [4, 4] URDF root frame in the object frame
    real_fk: object = None                           # callable(qpos dict) -> link transforms
    # the key shape_split hashes: None = the index (procedural); real assets: their content
    shape_key: int | None = None

    def __post_init__(self):
        check_category(self.category)
        if self.kind not in ("item", "articulated"):
            raise ValueError(f"asset kind must be 'item' or 'articulated', got {self.kind!r}")
        if self.source not in SOURCES:
            raise ValueError(f"asset source must be one of {SOURCES}, got {self.source!r}")

    # ------------------------------------------------------------------ common
    @property
    def name(self) -> str:
        """Stable identifier, e.g. ``mug-0007-s0`` (used for file names)."""
        return f"{self.category}-{self.index:04d}-s{self.seed}"

    @property
    def split(self) -> str:
        """Data split of this instance: :func:`o2o_core.categories.shape_split` of its
        ``shape_key`` (real assets: from their files' content, :mod:`.catalog`) or index."""
        return shape_split(self.category, self.index if self.shape_key is None else self.shape_key)

    @property
    def size(self) -> np.ndarray:
        """[3] axis-aligned box size in the object frame (closed pose for articulated)."""
        if self.kind == "item":
            return np.asarray(self.visual_mesh.extents, dtype=np.float64)
        if self.spec is None:
            return np.asarray(self.meta["size"], dtype=np.float64)
        lo, hi = self.spec.bounds()
        return hi - lo

    # ------------------------------------------------------------------ items
    @property
    def mass(self) -> float:
        """kg, from the collision pieces (items) at ``density``."""
        return float(sum(p.volume for p in self.collision_parts) * self.density)

    # ------------------------------------------------------------------ articulated
    @property
    def parts(self) -> list[PartInfo]:
        """Per-link semantics (articulated only), root first."""
        self._need_articulated()
        if self.spec is None:
            return list(self.real_parts)
        out = []
        for link in self.spec.links:
            joint = self.spec.joint_of(link.name)
            movable = joint is not None and joint.joint_type != "fixed"
            out.append(PartInfo(link.name, joint.name if movable else None, link.role,
                                joint.joint_type if movable else None,
                                tuple(joint.limits) if movable else (0.0, 0.0),
                                joint.closed_qpos if movable else 0.0, tuple(link.up_surfaces)))
        return out

    def link_meshes(self) -> dict[str, list[trimesh.Trimesh]]:
        """Visual meshes per link, each in its link frame (what a camera sees).

        The meshes are shared with the asset (as is ``visual_mesh``): copy before changing
        one in place.
        """
        self._need_articulated()
        if self.spec is None:
            return dict(self.real_link_meshes)
        return {link.name: link.visual_meshes() for link in self.spec.links}

    def link_transforms(self, qpos: dict[str, float] | None = None) -> dict[str, np.ndarray]:
        """Link name -> [4, 4] link frame in the object frame at ``qpos`` (joint name -> position;
        missing joints closed)."""
        self._need_articulated()
        if self.spec is None:
            return self.real_fk(qpos)
        return self.spec.link_transforms(qpos)

    def open_qpos(self, fraction: float) -> dict[str, float]:
        """Joint name -> lo + fraction * (hi - lo) for every movable joint."""
        return {p.joint: float(p.limits[0] + fraction * (p.limits[1] - p.limits[0]))
                for p in self.parts if p.joint is not None}

    @property
    def urdf_path(self) -> Path:
        """URDF with visual meshes and box collisions, written to ``cache_dir`` on first use."""
        return self._urdf(collision_only=False)

    @property
    def urdf_collision_only_path(self) -> Path:
        """URDF without ``<visual>`` (loads in SAPIEN without a Vulkan device)."""
        return self._urdf(collision_only=True)

    def _urdf(self, collision_only: bool) -> Path:
        self._need_articulated()
        if self.urdf_factory is not None:
            return self.urdf_factory(collision_only)
        from .urdf_writer import write_urdf
        root = Path(self.cache_dir) if self.cache_dir is not None else _default_cache_dir()
        folder = root / "urdf" / self.source / self.name
        return write_urdf(self.spec, folder, self.name, self.density, collision_only=collision_only)

    def _need_articulated(self):
        if self.kind != "articulated":
            raise ValueError(f"{self.name} is an item; this needs an articulated asset")

    def digest(self) -> str:
        """sha256 of the geometry (determinism checks, dataset provenance)."""
        h = hashlib.sha256(f"{self.category}/{self.index}/{self.seed}/{self.density:.6g}".encode())
        meshes = ([self.visual_mesh] + list(self.collision_parts)) if self.kind == "item" else \
            [m for ms in self.link_meshes().values() for m in ms]
        for m in meshes:
            h.update(np.ascontiguousarray(m.vertices, dtype=np.float64).tobytes())
            h.update(np.ascontiguousarray(m.faces, dtype=np.int64).tobytes())
        if self.kind == "articulated" and self.spec is not None:
            h.update(repr(self.spec.joints).encode())
            h.update(repr([l.boxes for l in self.spec.links]).encode())
        return h.hexdigest()


def _default_cache_dir() -> Path:
    import os
    import tempfile
    return Path(os.environ.get("O2O_ASSET_CACHE", Path(tempfile.gettempdir()) / "o2o_assets"))


def normalize_item_frame(visual: trimesh.Trimesh, parts: list[trimesh.Trimesh]):
    """Move an item so its visual box is centred on x = y = 0 with its bottom at z = 0.

    Returns (visual, parts), translated copies.
    """
    lo, hi = visual.bounds
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    def moved(mesh):       # a new mesh from arrays: much cheaper than Trimesh.copy()
        return trimesh.Trimesh(np.asarray(mesh.vertices) + shift, np.asarray(mesh.faces), process=False)
    return moved(visual), [moved(p) for p in parts]
