"""Shared pieces of the item generators: the result type, handles, rectangular containers.

Object frame: z up, metres; generators may build anywhere, the library re-centres the
item afterwards (:func:`sim_datagen.assets.asset.normalize_item_frame`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from . import primitives as P


@dataclass
class ItemGeometry:
    """What an item generator returns: watertight visual, convex collision pieces, density."""

    visual: trimesh.Trimesh
    parts: list[trimesh.Trimesh]
    density: float
    meta: dict = field(default_factory=dict)


def side_handle_path(x_root: float, z_center: float, half_height: float, reach: float,
                     count: int = 7, y: float = 0.0, direction: float = 1.0) -> np.ndarray:
    """A C-shaped handle in the x-z plane: both ends at ``x_root`` (inside the wall),
    bulging ``reach`` metres outwards along ``direction`` (+1: +x, -1: -x).  -> [count, 3]."""
    theta = np.linspace(-np.pi / 2, np.pi / 2, count)
    x = x_root + direction * reach * np.cos(theta)
    z = z_center + half_height * np.sin(theta)
    return np.stack([x, np.full(count, y), z], axis=1)


def bail_path(half_width: float, z_base: float, rise: float, count: int = 9,
              along_y: bool = False) -> np.ndarray:
    """An arch over the top (bucket bail, basket handle): ends at +-half_width, apex z_base + rise."""
    theta = np.linspace(0, np.pi, count)
    a = half_width * np.cos(theta)
    z = z_base + rise * np.sin(theta)
    zeros = np.zeros(count)
    return np.stack([zeros, a, z], axis=1) if along_y else np.stack([a, zeros, z], axis=1)


def horizontal_loop_path(x_root: float, z: float, half_width: float, reach: float,
                         direction: float, count: int = 7) -> np.ndarray:
    """A loop handle lying in a horizontal plane (pot lugs): ends at ``x_root``, y = +-half_width."""
    theta = np.linspace(-np.pi / 2, np.pi / 2, count)
    x = x_root + direction * reach * np.cos(theta)
    y = half_width * np.sin(theta)
    return np.stack([x, y, np.full(count, z)], axis=1)


def with_tubes(body_solid, body_parts: list[trimesh.Trimesh], paths: list[np.ndarray],
               tube_radius: float) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh]]:
    """Add handle tubes along ``paths`` to a body: visual union and collision pieces."""
    parts = list(body_parts)
    solids = [body_solid]
    for path in paths:
        tube = P.arc_tube_pieces(path, tube_radius)
        parts += tube
        solids += [P.hull_solid(t) for t in tube]
    return P.to_trimesh(P.union(solids)), parts


def open_box_container(length: float, width: float, height: float, wall: float,
                       floor: float) -> tuple[object, list[trimesh.Trimesh]]:
    """Open-top rectangular container (basket, square bin, open box).

    Returns (solid, collision pieces): a floor slab and four wall slabs; cavity open.
    """
    L, W, H = length, width, height
    outer = P.box_solid((0, 0, H / 2), (L, W, H))
    cavity = P.box_solid((0, 0, floor + H / 2 + 0.01), (L - 2 * wall, W - 2 * wall, H + 0.02))
    parts = [
        P.box_piece((0, 0, floor / 2), (L, W, floor)),
        P.box_piece(((L - wall) / 2, 0, (H + floor) / 2), (wall, W, H - floor)),
        P.box_piece((-(L - wall) / 2, 0, (H + floor) / 2), (wall, W, H - floor)),
        P.box_piece((0, (W - wall) / 2, (H + floor) / 2), (L - 2 * wall, wall, H - floor)),
        P.box_piece((0, -(W - wall) / 2, (H + floor) / 2), (L - 2 * wall, wall, H - floor)),
    ]
    return outer - cavity, parts


def open_round_container(outer: list[tuple[float, float]], wall: float, floor: float):
    """Open-top revolved container: (solid, collision pieces: floor disk + wall rings)."""
    return P.revolved_container(outer, wall, floor), P.profile_wall_rings(outer, wall, floor)


def closed_round_body(outer: list[tuple[float, float]]):
    """Closed revolved body: (solid, collision pieces: one frustum per profile band)."""
    return P.revolved_body(outer), P.closed_profile_pieces(outer)


def radius_at(profile: list[tuple[float, float]], z: float) -> float:
    """Outer radius of a revolved profile at height ``z`` (linear between samples)."""
    rs = np.array([p[0] for p in profile])
    zs = np.array([p[1] for p in profile])
    return float(np.interp(z, zs, rs))
