"""Evaluation figures: shaded 3D heatmaps from the scan's camera + top views, marks, colour bar."""

import numpy as np
import pytest
from PIL import Image

from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.scene import mug_cloud, table_scan
from o2o_core.evaluation.figures import heatmap_figure, sensitivity_figure, spread_heat, top_marks


@pytest.fixture(scope="module")
def sample_and_model():
    from o2o_core.benchmarks.random_model import randomised_model

    xyz, normals = table_scan(1500, items=2, seed=4, dense=30000)
    sample = dict(scene_xyz=xyz, scene_normals=normals, applicable=normals[:, 2] > 0.5,
                  object_xyz=mug_cloud(200), point=xyz[int(np.argmax(normals[:, 2]))],
                  scene_category="table", object_category="mug", label=1.0)
    return sample, randomised_model("ours", TINY, "placement", seed=2)


def test_top_marks_are_the_best_points_apart():
    xyz = np.array([[0, 0, 0], [0.01, 0, 0], [0.2, 0, 0], [0.4, 0, 0], [0.6, 0, 0]], np.float32)
    heat = np.array([0.9, 0.95, 0.5, 0.0, 0.7], np.float32)
    np.testing.assert_array_equal(top_marks(xyz, heat, count=3, min_distance=0.05), xyz[[1, 4, 2]])
    assert len(top_marks(xyz, np.zeros(5, np.float32))) == 0          # nothing scores: nothing marked


def test_spread_heat_gives_every_point_its_nearest_scored_value():
    xyz = np.array([[0, 0, 0], [0.1, 0, 0], [1, 0, 0], [1.1, 0, 0]], np.float32)
    np.testing.assert_array_equal(spread_heat(xyz, np.array([0, 2]), np.array([0.2, 0.8])), [0.2, 0.2, 0.8, 0.8])


def test_heatmap_and_sensitivity_figures_are_written(tmp_path, sample_and_model):
    sample, model = sample_and_model
    path = heatmap_figure(tmp_path / "h.png", model, "placement", [sample], title="t")
    img = Image.open(path)
    assert img.format == "PNG" and img.size == (1210, 319)              # 11.0 x 2.9 per row at 110 dpi
    rgb = np.asarray(img.convert("RGB"))
    plasma_top = np.array([240, 249, 33])                              # the colour bar's 1.0
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 500             # shaded, not flat colours
    red = (rgb[..., 0] > 170) & (rgb[..., 1] < 70) & (rgb[..., 2] < 70)
    assert red.sum() > 50                                               # the acting object is drawn
    cyan = (rgb[..., 0] < 60) & (rgb[..., 1] > 180) & (rgb[..., 2] > 200)
    assert cyan.sum() > 50                                              # top points marked
    assert (np.abs(rgb.astype(int) - plasma_top).max(axis=-1) <= 6).any()   # the colour bar's top is there
    path = sensitivity_figure(tmp_path / "s.png", model, "placement", sample, scales=(1.5,), yaws_deg=(90.0,))
    assert Image.open(path).size == (374, 616)                          # one column: 3.4 x 5.6 in at 110 dpi
