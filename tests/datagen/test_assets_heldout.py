"""Held-out categories differ from their nearest training category in a measurable trait:
jar vs can (bulging body, overhanging lid), bucket vs round trash can (wall taper, bail)."""

import numpy as np

N = 12


def _radius_at(mesh, z: float) -> float:
    """Largest horizontal distance from the axis of the mesh's cross-section at height ``z``."""
    section = mesh.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0])
    assert section is not None, z
    return float(np.linalg.norm(np.asarray(section.vertices)[:, :2], axis=1).max())


def _profile(mesh, count: int = 80):
    lo, hi = mesh.bounds[0][2], mesh.bounds[1][2]
    zs = np.linspace(lo + 0.002, hi - 0.002, count)
    return zs, np.array([_radius_at(mesh, z) for z in zs])


def _bulge_and_undercut(mesh):
    """(widest radius / radius 3 mm above the bottom, largest rise of the radius going up
    in the upper half: a lid wider than the neck under it)."""
    zs, rs = _profile(mesh)
    bottom = _radius_at(mesh, mesh.bounds[0][2] + 0.003)
    above = rs[len(rs) // 2:]
    undercut = max(float(above[k:].max() - above[k]) for k in range(len(above)))
    return rs.max() / bottom, undercut


def test_jar_bulges_and_has_an_overhanging_lid_unlike_a_can(lib):
    for i in range(N):
        bulge, undercut = _bulge_and_undercut(lib.get("jar", i).visual_mesh)
        assert bulge >= 1.1 and undercut >= 1.5e-3, (i, bulge, undercut)
        bulge, undercut = _bulge_and_undercut(lib.get("can", i).visual_mesh)
        assert bulge <= 1.09 and undercut <= 0.5e-3, (i, bulge, undercut)


def _taper_and_bail(mesh):
    """(radius 1 cm above the bottom / widest radius, horizontal distance of the highest point from the axis
    relative to the widest radius)."""
    v = np.asarray(mesh.vertices)
    widest = float(np.linalg.norm(v[:, :2], axis=1).max())
    top = v[int(np.argmax(v[:, 2]))]
    return _radius_at(mesh, mesh.bounds[0][2] + 0.01) / widest, float(np.linalg.norm(top[:2])) / widest


def test_bucket_is_tapered_with_a_bail_unlike_a_round_trash_can(lib):
    buckets = [_taper_and_bail(lib.get("bucket", i).visual_mesh) for i in range(N)]
    assert all(taper <= 0.78 and apex <= 0.5 for taper, apex in buckets), buckets
    rounds = [lib.get("trash_can", i) for i in range(3 * N)]
    rounds = [a for a in rounds if a.meta.get("shape") == "round"]
    assert len(rounds) >= 4
    cans = [_taper_and_bail(a.visual_mesh) for a in rounds]
    assert all(taper >= 0.8 and apex >= 0.9 for taper, apex in cans), cans


def test_generators_stay_deterministic_per_seed(lib):
    from sim_datagen.assets import AssetLibrary
    other = AssetLibrary()
    for cat in ("jar", "bucket"):
        a, b = lib.get(cat, 3), other.get(cat, 3)
        assert np.array_equal(a.visual_mesh.vertices, b.visual_mesh.vertices)
