"""A small software point renderer (numpy only): shaded 3D pictures of scans.

Each point is drawn as a disc facing the camera (a *splat*) whose size follows the local
point spacing and its depth; the nearest splat wins every pixel (a depth buffer), and
pin holes between splats are filled from their neighbours.  Colours are Lambert-shaded
by the point normals under two lights, one at the camera and one overhead, the brighter
one counting: a surface facing the camera or facing up (a table top, where most
affordances are) keeps its colour exactly, one seen edge-on darkens to ``ambient``.
Depth jumps between drawn surfaces are outlined (dark lines on bright colours, light ones on
dark colours) so objects stand out from what lies behind.

Frames: points in any z-up frame (cambase for scans: the scanning camera at the origin
looking along +x).  :func:`scan_camera` looks from the scan's camera (the origin) at the
cloud when the origin lies outside the cloud's box; otherwise from a point above and in
front of the cloud.  Image coordinates: column u to the right, row v down, pixel centres at
integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Largest splat radius in pixels.
MAX_RADIUS_PX = 6
#: Depth jump (relative) that is outlined.
EDGE_JUMP = 0.012


@dataclass(frozen=True)
class ViewCamera:
    """A pinhole camera.

    Attributes:
        eye: [3] position (world frame).
        rotation: [3, 3] world -> camera; rows: right, down, forward (unit vectors).
        focal: focal length in pixels (square pixels).
        width, height: image size in pixels.
        center: (cu, cv) principal point in pixels (default: the image centre).
    """

    eye: np.ndarray
    rotation: np.ndarray
    focal: float
    width: int
    height: int
    center: tuple[float, float] | None = None

    def project(self, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points [n, 3] -> (u [n], v [n] pixel coordinates, depth [n] along forward, m)."""
        cam = (np.asarray(xyz, dtype=np.float64) - self.eye) @ self.rotation.T
        depth = cam[:, 2]
        safe = np.where(depth > 1e-9, depth, np.nan)
        cu, cv = self.center if self.center is not None else ((self.width - 1) / 2, (self.height - 1) / 2)
        u = self.focal * cam[:, 0] / safe + cu
        v = self.focal * cam[:, 1] / safe + cv
        return u, v, depth


def look_at(eye, target, width: int, height: int, xyz: np.ndarray | None = None,
            up=(0.0, 0.0, 1.0), margin: float = 0.05, focal: float | None = None) -> ViewCamera:
    """Camera at ``eye`` looking at ``target`` with ``up`` up in the image.

    The focal length is ``focal`` when given (principal point at the image centre), else
    the largest one that keeps 99.5 % of ``xyz`` [n, 3] inside the image with a ``margin``
    (fraction of the size) on each side, with the principal point placed so that those
    points are centred in the image.
    """
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    forward = np.asarray(target, dtype=np.float64).reshape(3) - eye
    if not np.linalg.norm(forward) > 1e-9:
        raise ValueError("the camera's eye and target coincide")
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(right) < 1e-6:             # looking straight along up: any right will do
        right = np.cross(forward, [1.0, 0.0, 0.0] if abs(forward[0]) < 0.9 else [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    rotation = np.stack([right, np.cross(forward, right), forward])
    if focal is None:
        if xyz is None:
            raise ValueError("look_at needs xyz or focal")
        cam = (np.asarray(xyz, dtype=np.float64) - eye) @ rotation.T
        cam = cam[cam[:, 2] > 1e-6]
        if not len(cam):
            raise ValueError("no point lies in front of the camera")
        lo_x, hi_x = np.quantile(cam[:, 0] / cam[:, 2], [0.0025, 0.9975])
        lo_y, hi_y = np.quantile(cam[:, 1] / cam[:, 2], [0.0025, 0.9975])
        fit = 1.0 - 2.0 * margin
        focal = min(width * fit / max(hi_x - lo_x, 1e-9), height * fit / max(hi_y - lo_y, 1e-9))
        center = ((width - 1) / 2 - focal * (lo_x + hi_x) / 2, (height - 1) / 2 - focal * (lo_y + hi_y) / 2)
        return ViewCamera(eye=eye, rotation=rotation, focal=float(focal), width=int(width),
                          height=int(height), center=(float(center[0]), float(center[1])))
    return ViewCamera(eye=eye, rotation=rotation, focal=float(focal), width=int(width), height=int(height))


def scan_camera(xyz: np.ndarray, width: int, height: int, eye=None) -> ViewCamera:
    """A camera that sees the whole cloud [n, 3] (z up) as its scanner did.

    ``eye`` given: from there.  Else the scan's camera, the origin, when it lies outside
    the cloud's box (grown by 5 cm), as for cambase scans; else a viewpoint in front of
    and above the cloud (towards -x, 35 degrees up) at 1.6 times its size.  The camera
    looks at the cloud's median point.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    target = np.median(xyz, axis=0)
    if eye is None:
        lo, hi = xyz.min(axis=0) - 0.05, xyz.max(axis=0) + 0.05
        if ((lo <= 0.0) & (0.0 <= hi)).all():
            size = float(np.linalg.norm(hi - lo))
            direction = np.array([-np.cos(np.radians(35.0)), 0.0, np.sin(np.radians(35.0))])
            eye = target + 1.6 * size * direction
        else:
            eye = np.zeros(3)
    return look_at(eye, target, width, height, xyz=xyz)


def point_spacing(xyz: np.ndarray, neighbours: int = 3) -> np.ndarray:
    """[n] local point spacing (m): mean distance to the ``neighbours`` nearest other points.

    Capped at 4x the median so a stray point does not become a blob; 1 cm for a cloud of
    fewer than two points.
    """
    from scipy.spatial import cKDTree

    xyz = np.asarray(xyz, dtype=np.float64)
    if len(xyz) < 2:
        return np.full(len(xyz), 0.01)
    k = min(neighbours, len(xyz) - 1) + 1
    dist, _ = cKDTree(xyz).query(xyz, k=k, workers=-1)
    spacing = dist[:, 1:].mean(axis=1)
    median = float(np.median(spacing))
    if not median > 0:
        return np.full(len(xyz), 0.01)
    return np.clip(spacing, 0.25 * median, 4.0 * median)


@dataclass
class Splats:
    """A rendered picture.

    Attributes:
        rgb: [H, W, 3] float in [0, 1] (background where nothing was drawn).
        depth: [H, W] depth of the visible point (m; inf = background).
        index: [H, W] int64 row of the visible point in the rendered cloud (-1 = background).
        camera: the camera used.
    """

    rgb: np.ndarray
    depth: np.ndarray
    index: np.ndarray
    camera: ViewCamera


def render_splats(xyz: np.ndarray, colors: np.ndarray, camera: ViewCamera,
                  normals: np.ndarray | None = None, radius: float | None = None,
                  ambient: float = 0.35, background=(1.0, 1.0, 1.0), outline: bool = True) -> Splats:
    """Render points [n, 3] with colours [n, 3] (floats in [0, 1]) -> :class:`Splats`.

    Args:
        normals: [n, 3] unit normals (either orientation); None: estimated by local PCA.
        radius: splat radius in metres, one for all points (default: 0.7 x each point's
            local spacing, :func:`point_spacing`).
        ambient: brightness of a surface seen edge-on (1 = no shading); a surface facing
            the camera or facing up keeps its colour exactly.
        outline: darken the near side of depth jumps between drawn surfaces.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    colors = np.asarray(colors, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or colors.shape != xyz.shape:
        raise ValueError(f"need xyz [n, 3] and colors [n, 3], got {xyz.shape} and {colors.shape}")
    if normals is None:
        from o2o_core.inference.normals import estimate_normals

        normals = estimate_normals(xyz, sensor_origin=camera.eye)
    normals = np.asarray(normals, dtype=np.float64)
    if normals.shape != xyz.shape:
        raise ValueError(f"normals must have shape {xyz.shape}, got {normals.shape}")
    width, height = camera.width, camera.height
    u, v, depth = camera.project(xyz)
    front = np.flatnonzero((depth > 1e-6) & np.isfinite(u) & np.isfinite(v))
    radius = 0.7 * point_spacing(xyz)[front] if radius is None else float(radius)
    r_px = np.clip(camera.focal * radius / depth[front], 0.5, MAX_RADIUS_PX)
    cu, cv = np.rint(u[front]).astype(np.int64), np.rint(v[front]).astype(np.int64)
    rank = np.empty(len(front), dtype=np.int64)
    rank[np.argsort(depth[front], kind="stable")] = np.arange(len(front))      # 0 = nearest

    pix, key = [], []
    reach = int(np.ceil(r_px.max())) if len(front) else 0
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            sel = np.flatnonzero(r_px >= np.hypot(dx, dy) - 1e-9) if (dx or dy) else np.arange(len(front))
            px, py = cu[sel] + dx, cv[sel] + dy
            inside = (px >= 0) & (px < width) & (py >= 0) & (py < height)
            pix.append(py[inside] * width + px[inside])
            key.append(rank[sel[inside]])
    pix = np.concatenate(pix) if pix else np.zeros(0, np.int64)
    key = np.concatenate(key) if key else np.zeros(0, np.int64)
    order = np.argsort(pix * (len(front) + 1) + key, kind="stable")   # per pixel, nearest first
    pix, key = pix[order], key[order]
    first = np.ones(len(pix), dtype=bool)
    first[1:] = pix[1:] != pix[:-1]
    by_rank = front[np.argsort(rank)]                                  # rank -> point row

    index = np.full(height * width, -1, dtype=np.int64)
    index[pix[first]] = by_rank[key[first]]
    index = _fill_pin_holes(index.reshape(height, width), depth)
    seen = index >= 0
    rows = index[seen]
    depth_img = np.full((height, width), np.inf)
    depth_img[seen] = depth[rows]

    to_eye = camera.eye - xyz[rows]
    to_eye /= np.maximum(np.linalg.norm(to_eye, axis=1, keepdims=True), 1e-12)
    n = normals[rows] / np.maximum(np.linalg.norm(normals[rows], axis=1, keepdims=True), 1e-12)
    lambert = np.maximum(np.abs((n * to_eye).sum(axis=1)), np.abs(n[:, 2]))   # camera light, overhead light
    shade = ambient + (1.0 - ambient) * np.clip(lambert, 0.0, 1.0)
    rgb = np.empty((height, width, 3))
    rgb[:] = np.asarray(background, dtype=np.float64)
    rgb[seen] = colors[rows] * shade[:, None]
    if outline:  # dark lines on bright surfaces, light lines on dark ones (the colour map's 0 is dark)
        edge = _front_edges(depth_img)
        dark = edge & (rgb @ np.array([0.3, 0.59, 0.11]) < 0.25)
        rgb[edge & ~dark] *= 0.45
        rgb[dark] = 0.3 * rgb[dark] + 0.6
    return Splats(rgb=np.clip(rgb, 0.0, 1.0), depth=depth_img, index=index, camera=camera)


def _neighbours(image: np.ndarray, fill, offsets) -> np.ndarray:
    """[len(offsets), H, W] the image shifted by each (dy, dx) in {-1, 0, 1}^2 (edges: ``fill``)."""
    padded = np.pad(image, 1, constant_values=fill)
    h, w = image.shape
    return np.stack([padded[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] for dy, dx in offsets])


_RING = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def _fill_pin_holes(index: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Background pixels with at least 5 of 8 drawn neighbours take the nearest of them."""
    point_depth = np.where(index >= 0, depth[np.maximum(index, 0)], np.inf)
    near = _neighbours(point_depth, np.inf, _RING)                    # [8, H, W]
    hole = (index < 0) & (np.isfinite(near).sum(axis=0) >= 5)
    if not hole.any():
        return index
    best = np.argmin(near, axis=0)
    candidates = _neighbours(index, -1, _RING)
    out = index.copy()
    out[hole] = np.take_along_axis(candidates, best[None], axis=0)[0][hole]
    return out


def _front_edges(depth: np.ndarray) -> np.ndarray:
    """[H, W] bool: drawn pixels with a drawn 4-neighbour farther by more than EDGE_JUMP."""
    near = _neighbours(depth, np.inf, [(-1, 0), (1, 0), (0, -1), (0, 1)])
    with np.errstate(invalid="ignore"):
        edge = (np.isfinite(near) & (near > depth[None] * (1.0 + EDGE_JUMP))).any(axis=0)
    return edge & np.isfinite(depth)
