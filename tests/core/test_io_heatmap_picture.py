"""The heatmap PNG: a shaded 3D view from the scan's camera + colour bar + projections,
with colours that follow the scores and the suggestions marked where they are."""

import numpy as np
import pytest
from PIL import Image

from o2o_core.io import heatmap_picture
from o2o_core.io.splat import look_at, render_splats, scan_camera


def _table(n_side=70):
    """A table top 1.5 m below and 1.5-2.5 m in front of a cambase camera: xyz, normals, heat.

    The heat is a bump peaking at exactly 1 on the point nearest (2.0, 0.1), 0.5 on a ring.
    """
    g = np.linspace(0.0, 1.0, n_side)
    x, y = np.meshgrid(1.5 + g, -0.5 + g)
    xyz = np.c_[x.ravel(), y.ravel(), np.full(x.size, -1.5)].astype(np.float32)
    normals = np.tile(np.float32([0, 0, 1]), (len(xyz), 1))
    dist = np.linalg.norm(xyz[:, :2] - [2.0, 0.1], axis=1)
    top = int(np.argmin(dist))
    heat = np.exp(-((dist - dist[top]) / 0.15) ** 2 * np.log(2.0)).astype(np.float32)   # 1 at top, 0.5 at 0.15 m
    return xyz, normals, heat, top


def _png_pixel(png, box, splats, row):
    """RGB (0-255) in the PNG at the middle of the pixels where point ``row`` was drawn."""
    vs, us = np.nonzero(splats.index == row)
    assert len(vs), "the point is not visible"
    v, u = int(np.median(vs)), int(np.median(us))
    assert (splats.index[v - 1:v + 2, u - 1:u + 2] == row).all()   # a whole 3x3 block: robust to +-1 px
    return png[box[1] + v, box[0] + u].astype(int)


def test_picture_size_panels_and_colours_follow_the_scores(tmp_path):
    xyz, normals, heat, top = _table()
    mid = int(np.argmin(np.abs(heat - 0.5) + 10 * (np.abs(xyz[:, 1] - 0.1) > 0.01)))   # a 0.5 point
    applicable = np.ones(len(xyz), bool)
    off = int(np.argmin(np.linalg.norm(xyz[:, :2] - [1.7, -0.35], axis=1)))
    applicable[np.linalg.norm(xyz[:, :2] - xyz[off, :2], axis=1) < 0.05] = False
    mark = xyz[[int(np.argmin(np.linalg.norm(xyz[:, :2] - [2.3, -0.3], axis=1)))]]
    box = (np.array([1.9, 0.3, -1.45]), np.array([0.1, 0.1, 0.1]))      # the object's box, off the top point
    pic = heatmap_picture(tmp_path / "h.png", xyz, heat, marks=mark, normals=normals, applicable=applicable,
                          title="test", size_px=1000, boxes=[box])
    img = Image.open(pic.path)
    assert img.format == "PNG" and img.size == pic.size == (1000, 500)
    png = np.asarray(img.convert("RGB"))
    assert set(pic.panels) == {"view3d", "colorbar", "top", "side"}
    x0, y0, x1, y1 = pic.panels["view3d"]
    assert pic.splats.rgb.shape == (y1 - y0, x1 - x0, 3)           # the 3D view is drawn 1:1
    # the colour bar: its top pixel row is score 1, its middle 0.5
    bx0, by0, bx1, by1 = pic.panels["colorbar"]
    bar_top = png[by0 + 2, (bx0 + bx1) // 2].astype(int)
    bar_mid = png[(by0 + by1) // 2, (bx0 + bx1) // 2].astype(int)
    assert np.abs(bar_top - bar_mid).max() > 60
    # the top-scoring point is drawn in the colour bar's top colour (a table top is lit fully)
    assert np.abs(_png_pixel(png, pic.panels["view3d"], pic.splats, top) - bar_top).max() <= 4
    # a point scoring about 0.5 is drawn in the colour bar's colour at that height
    bar_at = png[int(round(by1 - 1 - heat[mid] * (by1 - by0 - 1))), (bx0 + bx1) // 2].astype(int)
    assert np.abs(_png_pixel(png, pic.panels["view3d"], pic.splats, mid) - bar_at).max() <= 6
    # not applicable: light grey, whatever its score
    grey = _png_pixel(png, pic.panels["view3d"], pic.splats, off)
    assert np.ptp(grey) <= 8 and grey.min() > 170
    # the suggestion is marked where its point is drawn (cyan ring around it)
    u, v, _ = pic.splats.camera.project(mark)
    ring = png[y0 + int(v[0]) - 14:y0 + int(v[0]) + 15, x0 + int(u[0]) - 14:x0 + int(u[0]) + 15].reshape(-1, 3)
    assert ((ring[:, 0] < 60) & (ring[:, 1] > 180) & (ring[:, 2] > 200)).any()
    # the box wireframe is drawn around where its centre projects
    bu, bv, _ = pic.splats.camera.project(box[0][None])
    near_box = png[y0 + int(bv[0]) - 40:y0 + int(bv[0]) + 40, x0 + int(bu[0]) - 40:x0 + int(bu[0]) + 40]
    green = (near_box[..., 0] < 80) & (near_box[..., 1] > 200) & (near_box[..., 2] > 60) & (near_box[..., 2] < 160)
    assert green.sum() > 20
    # the projections panel shows the points too
    tx0, ty0, tx1, ty1 = pic.panels["top"]
    assert len(np.unique(png[ty0:ty1, tx0:tx1].reshape(-1, 3), axis=0)) > 50


def test_depth_buffer_nearest_point_wins_and_shading_follows_the_normal():
    camera = look_at([0, 0, 0], [1, 0, 0], 64, 48, focal=40.0)
    far = np.array([[2.0, 0.0, 0.0]])
    near = np.array([[1.0, 0.0, 0.0]])
    xyz = np.concatenate([far, near])
    colors = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    facing = np.array([[-1.0, 0, 0], [-1.0, 0, 0]])
    img = render_splats(xyz, colors, camera, normals=facing, radius=0.02)
    centre = img.index[24, 32] if img.index[24, 32] >= 0 else img.index[23, 31]
    assert centre == 1                                            # the nearer point hides the far one
    assert img.rgb[img.index == 1][0] == pytest.approx([0.0, 1.0, 0.0])   # facing the camera: exact colour
    edge_on = render_splats(near, colors[1:], camera, normals=np.array([[0.0, 1.0, 0.0]]), radius=0.02,
                            ambient=0.35)
    assert edge_on.rgb[edge_on.index == 0][0] == pytest.approx([0.0, 0.35, 0.0])   # seen edge-on: ambient only
    assert (img.index == -1).sum() > 0.9 * img.index.size          # the rest is background


def test_scan_camera_and_bad_input(tmp_path):
    xyz, _, heat, _ = _table(20)
    assert np.allclose(scan_camera(xyz, 80, 60).eye, 0)           # cambase scan: the camera at the origin
    around = xyz - xyz.mean(0)                                      # the origin inside the cloud: look from above
    assert scan_camera(around, 80, 60).eye[2] > around[:, 2].max()
    with pytest.raises(ValueError, match="heat"):
        heatmap_picture(tmp_path / "x.png", xyz, heat[:3])
    with pytest.raises(ValueError, match="applicable"):
        heatmap_picture(tmp_path / "x.png", xyz, heat, applicable=np.ones(3, bool))
