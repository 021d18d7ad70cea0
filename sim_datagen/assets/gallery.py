"""Pictures of generated assets for people: a CPU ray-cast renderer and a labelled grid.

No GPU or Vulkan needed: open3d's ``RaycastingScene`` casts one ray per pixel, shading is
Lambert on the hit triangle's normal with a fixed light, and each mesh gets a colour
(articulated assets: one colour per role, parts opened).
"""

from __future__ import annotations

import numpy as np
import trimesh

from o2o_core.geometry.boxes import box_center_and_size

ROLE_COLORS = {"body": (0.72, 0.62, 0.50), "drawer": (0.35, 0.55, 0.80), "door": (0.45, 0.72, 0.45),
               "shelf": (0.85, 0.75, 0.30), "item": (0.80, 0.45, 0.40)}
BACKGROUND = np.array([1.0, 1.0, 1.0])


def asset_meshes(asset, open_fraction: float = 0.7) -> list[tuple[trimesh.Trimesh, tuple]]:
    """(mesh in the object frame, rgb) pairs of an asset; articulated parts opened."""
    if asset.kind == "item":
        return [(asset.visual_mesh, ROLE_COLORS["item"])]
    transforms = asset.link_transforms(asset.open_qpos(open_fraction))
    roles = {p.link: p.role for p in asset.parts}
    out = []
    for name, meshes in asset.link_meshes().items():
        for m in meshes:
            w = m.copy()
            w.apply_transform(transforms[name])
            out.append((w, ROLE_COLORS.get(roles.get(name), ROLE_COLORS["body"])))
    return out


def render(meshes: list[tuple[trimesh.Trimesh, tuple]], size: int = 256, azimuth_deg: float = 35.0,
           elevation_deg: float = 25.0, fov_deg: float = 35.0) -> np.ndarray:
    """Render coloured meshes (z up, object front +x) -> [size, size, 3] uint8 image.

    The camera looks at the meshes' box centre from ``azimuth_deg`` (from +x towards +y)
    and ``elevation_deg`` above the horizon, far enough that the bounding sphere fits.
    """
    import open3d as o3d
    scene = o3d.t.geometry.RaycastingScene()
    colors, normals = [], []
    for mesh, rgb in meshes:
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
        colors.append(np.tile(np.asarray(rgb, np.float32), (len(mesh.faces), 1)))
        normals.append(np.asarray(mesh.face_normals, np.float32))
    allv = np.concatenate([np.asarray(m.vertices) for m, _ in meshes])
    center, extent = box_center_and_size(allv)
    radius = max(float(np.linalg.norm(extent)) / 2, 1e-3)
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    eye = center + direction * radius / np.sin(np.radians(fov_deg) / 2) * 1.05
    rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        fov_deg, o3d.core.Tensor(center.astype(np.float32)), o3d.core.Tensor(eye.astype(np.float32)),
        o3d.core.Tensor(np.array([0, 0, 1], np.float32)), size, size)
    hits = scene.cast_rays(rays)
    geom = hits["geometry_ids"].numpy()
    prim = hits["primitive_ids"].numpy()
    valid = geom != o3d.t.geometry.RaycastingScene.INVALID_ID
    image = np.tile(BACKGROUND, (size, size, 1))
    if valid.any():
        g, p = geom[valid], prim[valid]
        n = np.stack([normals[gi][pi] for gi, pi in zip(g, p)])
        c = np.stack([colors[gi][pi] for gi, pi in zip(g, p)])
        view = -rays.numpy()[..., 3:][valid]
        view /= np.linalg.norm(view, axis=1, keepdims=True)
        n = np.where((np.sum(n * view, axis=1) < 0)[:, None], -n, n)     # light both faces
        light = direction + np.array([0.3, -0.5, 0.8])
        light /= np.linalg.norm(light)
        shade = 0.35 + 0.65 * np.clip(n @ light, 0.0, 1.0)
        image[valid] = c * shade[:, None]
    # open3d's pinhole rays come out rotated by 180 degrees for an up vector of +z
    return (np.clip(image[::-1, ::-1], 0, 1) * 255).astype(np.uint8)


def gallery(assets: list, columns: int = 4, tile: int = 256, title: str | None = None):
    """A labelled grid of rendered assets -> ``PIL.Image``."""
    from PIL import Image, ImageDraw
    if not assets:
        raise ValueError("gallery needs at least one asset")
    columns = max(1, min(columns, len(assets)))
    rows = (len(assets) + columns - 1) // columns
    head = 28 if title else 0
    label = 30                                    # two text lines under each tile
    canvas = Image.new("RGB", (columns * tile, rows * (tile + label) + head), "white")
    draw = ImageDraw.Draw(canvas)
    if title:
        draw.text((8, 8), title, fill=(0, 0, 0))
    for k, asset in enumerate(assets):
        r, c = divmod(k, columns)
        img = Image.fromarray(render(asset_meshes(asset), tile))
        x, y = c * tile, head + r * (tile + label)
        canvas.paste(img, (x, y))
        s = asset.size
        draw.text((x + 4, y + tile + 1), asset.name, fill=(40, 40, 40))
        draw.text((x + 4, y + tile + 14), f"{s[0]:.2f} x {s[1]:.2f} x {s[2]:.2f} m ({asset.split})",
                  fill=(90, 90, 90))
    return canvas
