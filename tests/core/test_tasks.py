"""Task specs (offsets, masks) and the category split."""

import numpy as np
import pytest

from o2o_core import categories, tasks


def test_offsets_match_the_paper():
    size = np.array([0.2, 0.1, 0.3])
    np.testing.assert_allclose(tasks.get_task("placement").start_offset(size), [0, 0, 0.16])
    np.testing.assert_allclose(tasks.get_task("fitting").start_offset(size), [0, 0, 0.16])
    np.testing.assert_allclose(tasks.get_task("pushing").start_offset(size), [-0.2, 0, 0.17])
    np.testing.assert_allclose(tasks.get_task("stacking").start_offset(size), [0, 0, 0.15])


def test_offsets_work_on_torch_batches():
    torch = pytest.importorskip("torch")
    size = torch.tensor([[0.2, 0.1, 0.3], [0.4, 0.4, 0.1]])
    out = tasks.get_task("pushing").start_offset(size)
    assert torch.allclose(out, torch.tensor([[-0.2, 0, 0.17], [-0.3, 0, 0.07]]))


def test_place_object_puts_bottom_just_above_point():
    rng = np.random.default_rng(0)
    obj = rng.uniform(-1, 1, (100, 3)).astype(np.float32) * [0.05, 0.05, 0.1]
    moved = tasks.place_object("placement", obj, np.array([1.0, 2.0, 0.5], np.float32))
    assert moved[:, 2].min() == pytest.approx(0.51, abs=1e-6)
    pushed = tasks.place_object("pushing", obj, np.array([0.0, 0.0, 0.0], np.float32))
    assert pushed[:, 0].max() == pytest.approx(-0.1, abs=1e-6)  # front face 10 cm behind p


def test_masks():
    xyz = np.array([[0, 0, 0.0], [0, 0, 0.5], [0, 0, 0.98], [0, 0, 1.0]], np.float32)
    normals = np.array([[0, 0, 1.0], [1, 0, 0], [0, 0, 1], [0, 0, 1]], np.float32)
    app, pos = tasks.task_masks("placement", xyz, normals)
    assert app.all() and pos.tolist() == [True, False, True, True]
    app, pos = tasks.task_masks("fitting", xyz, normals)
    assert app.tolist() == [True, True, False, False] and pos.tolist() == [True, False, False, False]
    app, pos = tasks.task_masks("stacking", xyz)
    assert app.tolist() == [True, False, False, False] and (app == pos).all()
    with pytest.raises(ValueError, match="unknown task"):
        tasks.task_masks("juggling", xyz, normals)
    # A scanned ground slab: its up-facing top at z = 0 and a few side-face points down to
    # -2 cm; the ground is the top, not the lowest points.
    rng = np.random.default_rng(1)
    top = np.c_[rng.uniform(-1, 1, (200, 2)), np.zeros(200)]
    side = np.c_[np.full(10, 1.0), rng.uniform(-1, 1, 10), -rng.uniform(0, 0.02, 10)]
    box = np.c_[rng.uniform(-0.1, 0.1, (30, 2)), np.full(30, 0.2)]          # an item's top
    slab = np.vstack([top, side, box]).astype(np.float32)
    up = np.tile([0, 0, 1.0], (240, 1)).astype(np.float32)
    up[200:210] = [1, 0, 0]
    app, _ = tasks.task_masks("stacking", slab, up)
    assert app[:200].all() and not app[200:].any()
    with pytest.raises(ValueError, match="normals"):
        tasks.task_masks("placement", xyz)


def test_category_split_is_the_papers():
    assert len(categories.ALL_CATEGORIES) == 18
    assert len(categories.TRAIN_CATEGORIES) == 12
    assert categories.shape_split("jar", 3) == "test_cat"
    splits = [categories.shape_split("mug", i) for i in range(400)]
    frac = splits.count("train_cat_test_shape") / len(splits)
    assert 0.18 < frac < 0.32
    assert splits == [categories.shape_split("mug", i) for i in range(400)]
    with pytest.raises(ValueError):
        categories.shape_split("sofa", 0)
