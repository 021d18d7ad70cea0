"""Synthetic but realistic inputs for ``o2o bench`` and tests: a box-table scan and a mug.

Built with numpy + trimesh only (``o2o_core`` never imports SAPIEN or sim_datagen).

Scene (world: z up, ground at z = 0): a 1.6 x 1.6 m ground plane, a table (box top 0.9 x 0.6 x 0.03 m
at 0.72 m on four legs) and a few items (boxes and cylinders) standing on the table top.
The "scan" is what a camera sees: dense surface samples are z-buffered in a 448 x 448
pinhole image with vertical field of view 35 deg (the data generator's camera, ``sim_datagen.camera``), and ``n`` visible
samples are drawn.  The camera looks at the table top's centre from 1.2 m away and 0.9 m above it,
and the cloud is returned in its **cambase** frame (origin at the camera, z up, x = the
viewing direction projected on the ground), with normals facing the camera.

Acting object: a mug (outer radius 4 cm, height 10 cm, 4 mm wall, a box handle), a
complete cloud of ``m`` surface samples, box-centred at the origin, z up.
"""

from __future__ import annotations

import numpy as np

from o2o_core.geometry.boxes import box_centred

#: Camera intrinsics of the scan (``sim_datagen.camera`` defaults).
IMAGE_SIZE = 448
FOVY_DEG = 35.0
TABLE_TOP_Z = 0.75


def _table_scene(rng: np.random.Generator, items: int):
    import trimesh

    parts = [trimesh.creation.box((1.6, 1.6, 0.02), trimesh.transformations.translation_matrix((0, 0, -0.01)))]
    top = trimesh.creation.box((0.9, 0.6, 0.03))
    top.apply_translation((0, 0, TABLE_TOP_Z - 0.015))
    parts.append(top)
    for sx in (-0.4, 0.4):
        for sy in (-0.25, 0.25):
            leg = trimesh.creation.box((0.04, 0.04, TABLE_TOP_Z - 0.03))
            leg.apply_translation((sx, sy, (TABLE_TOP_Z - 0.03) / 2))
            parts.append(leg)
    placed: list[tuple[float, float, float]] = []
    while len(placed) < items:
        x, y = rng.uniform(-0.35, 0.35), rng.uniform(-0.22, 0.22)
        r = rng.uniform(0.04, 0.09)
        if any(np.hypot(x - px, y - py) < r + pr + 0.03 for px, py, pr in placed):
            continue
        h = rng.uniform(0.05, 0.25)
        if rng.random() < 0.5:
            item = trimesh.creation.box((1.4 * r, 1.4 * r * rng.uniform(0.6, 1.0), h))
            item.apply_transform(trimesh.transformations.rotation_matrix(rng.uniform(0, np.pi), (0, 0, 1)))
        else:
            item = trimesh.creation.cylinder(radius=r * 0.8, height=h, sections=32)
        item.apply_translation((x, y, TABLE_TOP_Z + h / 2))
        parts.append(item)
        placed.append((x, y, r))
    return parts


def _sample(meshes, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    areas = np.array([m.area for m in meshes])
    counts = rng.multinomial(count, areas / areas.sum())
    pts, nrm = [], []
    for mesh, c in zip(meshes, counts):
        if c == 0:
            continue
        faces = rng.choice(len(mesh.faces), size=c, p=mesh.area_faces / mesh.area)
        tri = mesh.triangles[faces]
        u, v = rng.random((2, c, 1))
        flip = (u + v) > 1
        u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
        pts.append(tri[:, 0] + u * (tri[:, 1] - tri[:, 0]) + v * (tri[:, 2] - tri[:, 0]))
        nrm.append(mesh.face_normals[faces])
    return np.concatenate(pts), np.concatenate(nrm)


def table_scan(n: int = 10000, items: int = 4, seed: int = 0,
               dense: int = 400000) -> tuple[np.ndarray, np.ndarray]:
    """A partial scan of a cluttered table -> (xyz [n, 3] f32, normals [n, 3] f32), cambase.

    ``dense`` surface samples are z-buffered; ``n`` visible ones are drawn without
    replacement (with replacement only if fewer are visible).
    """
    if n < 1 or items < 0:
        raise ValueError(f"need n >= 1 and items >= 0, got n={n}, items={items}")
    rng = np.random.default_rng(seed)
    pts, nrm = _sample(_table_scene(rng, items), dense, rng)
    azimuth = rng.uniform(-0.5, 0.5)
    eye = np.array([-1.2 * np.cos(azimuth), -1.2 * np.sin(azimuth), TABLE_TOP_Z + 0.9])
    forward = -eye.copy()
    forward[2] = TABLE_TOP_Z - eye[2]
    forward /= np.linalg.norm(forward)
    x_base = np.array([forward[0], forward[1], 0.0]) / np.hypot(forward[0], forward[1])
    world2cambase = np.stack([x_base, np.cross([0.0, 0.0, 1.0], x_base), [0.0, 0.0, 1.0]])
    rel = (pts - eye) @ world2cambase.T                       # cambase coordinates
    normals = nrm @ world2cambase.T
    # Pinhole camera: optical axis = forward (pitched down), image up ~ world up.
    f_cam = world2cambase @ forward
    right = np.cross(f_cam, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, f_cam)
    depth = rel @ f_cam
    focal = (IMAGE_SIZE / 2) / np.tan(np.radians(FOVY_DEG) / 2)
    ok = depth > 0.1
    u = np.floor(focal * (rel @ right) / np.maximum(depth, 1e-6) + IMAGE_SIZE / 2).astype(np.int64)
    v = np.floor(-focal * (rel @ up) / np.maximum(depth, 1e-6) + IMAGE_SIZE / 2).astype(np.int64)
    ok &= (u >= 0) & (u < IMAGE_SIZE) & (v >= 0) & (v < IMAGE_SIZE)
    ok &= (normals * -rel).sum(axis=1) > 0                    # front faces only
    pix = np.where(ok, v * IMAGE_SIZE + u, -1)
    zbuf = np.full(IMAGE_SIZE * IMAGE_SIZE, np.inf)
    np.minimum.at(zbuf, pix[ok], depth[ok])
    visible = np.flatnonzero(ok)
    visible = visible[depth[visible] <= zbuf[pix[visible]] + 0.005]
    pick = rng.choice(visible, size=n, replace=len(visible) < n)
    return rel[pick].astype(np.float32), normals[pick].astype(np.float32)


def mug_cloud(m: int = 1000, seed: int = 0) -> np.ndarray:
    """Complete surface cloud [m, 3] f32 of a mug, box-centred at the origin, z up."""
    import trimesh

    if m < 1:
        raise ValueError(f"need m >= 1, got {m}")
    rng = np.random.default_rng(seed + 7919)
    outer = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48)
    inner = trimesh.creation.cylinder(radius=0.036, height=0.096, sections=48)
    inner.apply_translation((0, 0, 0.002))
    handle = trimesh.creation.box((0.03, 0.012, 0.06))
    handle.apply_translation((0.055, 0, 0))
    pts, _ = _sample([outer, inner, handle], m, rng)
    return box_centred(pts).astype(np.float32)
