"""Convex pieces and watertight solids for the procedural asset library.

Object frame everywhere: z up, metres.  Two kinds of geometry come out of here:

* **convex pieces** (``trimesh.Trimesh``, each the convex hull of a handful of points):
  the collision geometry.  A container's cavity stays open because its collision is a
  floor disk plus a ring of wall segments, never one hull around the whole object.
* **solids** (``manifold3d.Manifold``): revolved profiles, boxes and hull pieces united
  into one watertight visual mesh (:func:`to_trimesh`).

Revolved profiles are lists of ``(r, z)`` pairs (radius, height) of the *outer* surface
from the bottom up; containers subtract an inner profile.
"""

from __future__ import annotations

import numpy as np
import trimesh
from manifold3d import CrossSection, Manifold, OpType

#: Segments around a revolved visual surface; collision wall rings use fewer.
VISUAL_SEGMENTS = 40
#: Wall segments of a collision ring (each one a convex annular sector).
RING_SEGMENTS = 16


def hull(points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull of ``points`` [k, 3] as a watertight trimesh (float64, outward faces).

    Straight from qhull (scipy) with faces turned to agree with qhull's outward facet
    normals: ~20x faster than ``trimesh.convex.convex_hull`` for the few-point pieces here.
    """
    from scipy.spatial import ConvexHull
    pts = np.asarray(points, dtype=np.float64)
    h = ConvexHull(pts)
    faces = h.simplices.copy()
    a, b, c = pts[faces[:, 0]], pts[faces[:, 1]], pts[faces[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), h.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    used, inverse = np.unique(faces, return_inverse=True)
    return trimesh.Trimesh(pts[used], inverse.reshape(-1, 3), process=False)


def loft(bottom: np.ndarray, top: np.ndarray) -> trimesh.Trimesh:
    """Closed solid between two k-gons [k, 3] with matching vertex order (k >= 3).

    For a frustum band, a disk or an annular wall sector the result is exactly convex;
    faces are built directly (no hull computation) and oriented outwards.
    """
    k = len(bottom)
    idx = np.arange(k)
    nxt = (idx + 1) % k
    sides = np.concatenate([np.stack([idx, nxt, nxt + k], 1), np.stack([idx, nxt + k, idx + k], 1)])
    fan = np.stack([np.zeros(k - 2, int), np.arange(1, k - 1), np.arange(2, k)], 1)
    faces = np.concatenate([sides, fan[:, ::-1], fan + k])
    verts = np.concatenate([bottom, top]).astype(np.float64)
    mesh = trimesh.Trimesh(verts, faces, process=False)
    if _signed_volume(verts, faces) < 0:
        mesh.invert()
    return mesh


def _signed_volume(verts: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def box_piece(center, size) -> trimesh.Trimesh:
    """Axis-aligned box of ``size`` [3] centred at ``center`` [3]."""
    return trimesh.creation.box(extents=np.asarray(size, float),
                                transform=trimesh.transformations.translation_matrix(center))


def ring_points(radius: float, z: float, count: int, phase: float = 0.0) -> np.ndarray:
    """``count`` points on a horizontal circle -> [count, 3]."""
    ang = phase + np.arange(count) * (2 * np.pi / count)
    return np.stack([radius * np.cos(ang), radius * np.sin(ang), np.full(count, z)], axis=1)


def disk_piece(radius: float, z0: float, z1: float, segments: int = RING_SEGMENTS) -> trimesh.Trimesh:
    """Convex polygonal disk (prism) of ``radius`` between heights z0 < z1."""
    return loft(ring_points(radius, z0, segments), ring_points(radius, z1, segments))


def frustum_piece(r0: float, z0: float, r1: float, z1: float,
                  segments: int = RING_SEGMENTS) -> trimesh.Trimesh:
    """Convex frustum: radius r0 at z0, r1 at z1 (a solid band of a closed revolved body)."""
    return loft(ring_points(max(r0, 1e-4), z0, segments), ring_points(max(r1, 1e-4), z1, segments))


def wall_ring(r_in0: float, r_out0: float, z0: float, r_in1: float, r_out1: float, z1: float,
              segments: int = RING_SEGMENTS) -> list[trimesh.Trimesh]:
    """A band of a (possibly tapered) round wall as ``segments`` convex annular sectors.

    Inner/outer radii at the bottom (z0) and top (z1) of the band.  Adjacent sectors share
    their side faces, so the ring is closed while its inside stays empty.  Each sector is
    the loft between its two side quads; all sectors share one face template.
    """
    rz = np.array([(r_in0, z0), (r_out0, z0), (r_out1, z1), (r_in1, z1)], dtype=np.float64)
    ang = np.arange(segments + 1) * (2 * np.pi / segments)
    quads = np.stack([rz[None, :, 0] * np.cos(ang)[:, None], rz[None, :, 0] * np.sin(ang)[:, None],
                      np.broadcast_to(rz[None, :, 1], (segments + 1, 4))], axis=2)     # [n+1, 4, 3]
    first = loft(quads[0], quads[1])
    faces = np.asarray(first.faces)
    return [first] + [trimesh.Trimesh(np.concatenate([quads[k], quads[k + 1]]), faces, process=False)
                      for k in range(1, segments)]


def profile_wall_rings(outer: list[tuple[float, float]], thickness: float, floor: float,
                       segments: int = RING_SEGMENTS) -> list[trimesh.Trimesh]:
    """Collision of an open container whose outer surface is ``outer`` [(r, z), ...].

    Returns a floor disk (bottom ``floor`` metres) and one wall ring per profile band
    above the floor; wall thickness ``thickness`` measured horizontally.
    """
    pieces = [disk_piece(outer[0][0], outer[0][1], outer[0][1] + floor, segments)]
    pts = _resample_from(outer, outer[0][1] + floor)
    for (r0, z0), (r1, z1) in zip(pts[:-1], pts[1:]):
        pieces += wall_ring(max(r0 - thickness, 1e-3), r0, z0, max(r1 - thickness, 1e-3), r1, z1,
                            segments)
    return pieces


def _resample_from(profile: list[tuple[float, float]], z_start: float) -> list[tuple[float, float]]:
    """The part of ``profile`` above ``z_start`` (interpolating the radius there)."""
    out = []
    for (r0, z0), (r1, z1) in zip(profile[:-1], profile[1:]):
        if z1 <= z_start:
            continue
        if z0 < z_start:
            t = (z_start - z0) / (z1 - z0)
            out.append((r0 + t * (r1 - r0), z_start))
        elif not out:
            out.append((r0, z0))
        out.append((r1, z1))
    return out


def closed_profile_pieces(outer: list[tuple[float, float]],
                          segments: int = RING_SEGMENTS) -> list[trimesh.Trimesh]:
    """Collision of a closed revolved body (bottle, can): one convex frustum per band."""
    return [frustum_piece(r0, z0, r1, z1, segments)
            for (r0, z0), (r1, z1) in zip(outer[:-1], outer[1:]) if z1 > z0 + 1e-6]


def arc_tube_pieces(path: np.ndarray, radius: float, sides: int = 6) -> list[trimesh.Trimesh]:
    """A bent rod (handle, bail) along ``path`` [k, 3] as k-1 convex tube segments.

    Each segment is the hull of two small polygons (``sides`` corners, ``radius``) around
    consecutive path points, perpendicular to the local direction.
    """
    path = np.asarray(path, float)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    rings = []
    for p, t in zip(path, tangents):
        ref = np.array([0.0, 0.0, 1.0]) if abs(t[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        u = np.cross(t, ref)
        u /= np.linalg.norm(u)
        v = np.cross(t, u)
        ang = np.arange(sides) * (2 * np.pi / sides)
        rings.append(p + radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v))
    return [hull(np.concatenate([a, b])) for a, b in zip(rings[:-1], rings[1:])]


# --------------------------------------------------------------------------- solids
def revolve(profile: list[tuple[float, float]], segments: int = VISUAL_SEGMENTS) -> Manifold:
    """Solid of revolution about z of the closed 2-D polygon ``profile`` [(r, z), ...].

    ``profile`` lists the outline counter-clockwise in the (r, z) half plane, r >= 0.
    """
    poly = np.asarray(profile, dtype=np.float64)
    if _signed_area(poly) < 0:
        poly = poly[::-1]
    return Manifold.revolve(CrossSection([poly]), circular_segments=segments)


def revolved_body(outer: list[tuple[float, float]], segments: int = VISUAL_SEGMENTS) -> Manifold:
    """Closed solid whose outer surface is ``outer`` [(r, z), ...] (bottom to top)."""
    z_lo, z_hi = outer[0][1], outer[-1][1]
    return revolve([(0.0, z_lo)] + list(outer) + [(0.0, z_hi)], segments)


def revolved_container(outer: list[tuple[float, float]], thickness: float, floor: float,
                       segments: int = VISUAL_SEGMENTS) -> Manifold:
    """Open-top container: one revolve of its wall cross-section (outer profile up, inner
    profile down, floor ``floor`` thick, walls ``thickness`` thick measured horizontally).
    No boolean operation is needed, so this is fast and exactly watertight."""
    inner = [(max(r - thickness, 1e-3), z) for r, z in _resample_from(outer, outer[0][1] + floor)]
    section = [(0.0, outer[0][1])] + list(outer) + inner[::-1] + [(0.0, inner[0][1])]
    return revolve(section, segments)


def box_solid(center, size) -> Manifold:
    """Axis-aligned solid box."""
    return Manifold.cube(np.asarray(size, float), center=True).translate(np.asarray(center, float))


def hull_solid(mesh: trimesh.Trimesh) -> Manifold:
    """A convex piece as a manifold solid (for visual unions)."""
    return Manifold.hull_points(np.asarray(mesh.vertices, dtype=np.float64))


def union(solids: list[Manifold]) -> Manifold:
    """Boolean union of several solids."""
    return Manifold.batch_boolean(list(solids), OpType.Add)


def to_trimesh(solid: Manifold) -> trimesh.Trimesh:
    """A manifold solid as a watertight trimesh (float64 vertices, merged, outward faces)."""
    mesh = solid.to_mesh()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    # process=False: manifold may keep two vertices at one position where solids touch;
    # merging them would make the mesh non-manifold.
    return trimesh.Trimesh(verts, faces, process=False)


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
