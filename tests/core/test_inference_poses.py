"""Pose suggestions (NMS, start poses, quaternions), PCA normals, 3-NN backends, BN folding."""

import numpy as np
import pytest
import torch

from o2o_core.geometry.rotations import yaw_to_quat_xyzw
from o2o_core.inference.folding import fold_shared_mlp
from o2o_core.inference.normals import estimate_normals
from o2o_core.inference.poses import make_suggestions, non_max_suppression, start_position
from o2o_core.inference.three_nn import three_nn_brute, three_nn_kdtree
from o2o_core.inference.yaw import yaw_grid
from o2o_core.tasks import get_task


def test_nms_respects_distance_sorted_and_min_score():
    gen = np.random.default_rng(0)
    pts = gen.uniform(0, 0.5, (300, 3))
    scores = gen.random(300)
    picks = non_max_suppression(pts, scores, top_k=20, min_distance=0.08, min_score=0.1)
    assert 0 < len(picks) <= 20
    assert np.all(np.diff(scores[picks]) <= 0)
    assert (scores[picks] >= 0.1).all()
    d = np.linalg.norm(pts[picks][:, None] - pts[picks][None], axis=-1)
    assert d[~np.eye(len(picks), dtype=bool)].min() >= 0.08
    assert picks[0] == np.argmax(scores)
    # every rejected candidate above the last pick's score is within min_distance of a better pick
    for i in np.flatnonzero(scores > scores[picks[-1]]):
        if i not in picks:
            better = picks[scores[picks] >= scores[i]]
            assert np.linalg.norm(pts[better] - pts[i], axis=1).min() < 0.08


def test_nms_edge_cases():
    pts = np.zeros((3, 3))
    assert list(non_max_suppression(pts, np.array([0.2, 0.9, 0.5]), 5, 0.01)) == [1]
    assert list(non_max_suppression(pts, np.array([0.2, 0.9, 0.5]), 5, 0.0)) == [1, 2, 0]
    assert len(non_max_suppression(pts, np.array([0.2, 0.9, 0.5]), 0, 0.0)) == 0
    assert len(non_max_suppression(pts, np.array([0.2, 0.3, 0.5]), 5, 0.0, min_score=0.6)) == 0
    with pytest.raises(ValueError):
        non_max_suppression(pts, np.zeros(2), 5, 0.1)
    with pytest.raises(ValueError):
        non_max_suppression(pts, np.zeros(3), 5, -1.0)


def test_suggestions_are_start_poses():
    obj = np.array([[-0.1, -0.02, -0.05], [0.1, 0.02, 0.05]], dtype=np.float32)   # 0.2 x 0.04 x 0.1 box
    scene = np.array([[0, 0, 0], [1, 0, 0], [1.01, 0, 0], [2, 0, 0]], dtype=np.float32)
    yaw = np.pi / 2
    sugg = make_suggestions("pushing", scene, obj, np.array([0, 1, 2, 3]), np.array([0.3, 0.9, 0.8, 0.1]),
                            np.array([0.0, yaw, 0.0, 0.0]), top_k=5, min_distance=0.05, min_score=0.2)
    assert [s.point_index for s in sugg] == [1, 0]
    best = sugg[0]
    # turned by 90 deg the box is 0.04 x 0.2 x 0.1: pushing offset r = (-0.02 - 0.1, 0, 0.05 + 0.02)
    np.testing.assert_allclose(best.position, [1 - 0.12, 0, 0.07], atol=1e-6)
    np.testing.assert_allclose(best.contact_point, scene[1])
    np.testing.assert_allclose(best.orientation_xyzw, [0, 0, np.sin(yaw / 2), np.cos(yaw / 2)])
    assert best.score == pytest.approx(0.9) and best.yaw == pytest.approx(yaw)
    np.testing.assert_allclose(sugg[1].position, get_task("pushing").start_center(scene[0], np.array([0.2, 0.04, 0.1])),
                               atol=1e-6)
    np.testing.assert_allclose(start_position("placement", np.zeros(3), obj, 0.3)[2], 0.06, atol=1e-6)


def test_yaw_helpers():
    np.testing.assert_allclose(yaw_grid(4), [0, np.pi / 2, np.pi, 3 * np.pi / 2], atol=1e-6)
    assert yaw_grid(1).tolist() == [0.0]
    with pytest.raises(ValueError):
        yaw_grid(0)
    q = yaw_to_quat_xyzw(1.0)
    assert np.linalg.norm(q) == pytest.approx(1.0) and q[:2].tolist() == [0.0, 0.0]


def test_pca_normals_face_the_sensor_or_up():
    gen = np.random.default_rng(1)
    plane = np.c_[gen.uniform(-1, 1, (500, 2)), np.full(500, -1.0)].astype(np.float32)
    n = estimate_normals(plane)                               # sensor at the origin, above the plane
    np.testing.assert_allclose(n[:, 2], 1.0, atol=1e-4)
    wall = np.c_[np.full(400, 2.0), gen.uniform(-1, 1, (400, 2))].astype(np.float32)
    n = estimate_normals(wall)                                # facing the origin: -x
    np.testing.assert_allclose(n[:, 0], -1.0, atol=1e-4)
    n = estimate_normals(plane + np.float32([0, 0, 3]), sensor_origin=None)
    np.testing.assert_allclose(n[:, 2], 1.0, atol=1e-4)
    assert estimate_normals(plane[:2]).tolist() == [[0, 0, 1], [0, 0, 1]]


def test_kdtree_three_nn_equals_brute_force_with_duplicates():
    gen = torch.Generator().manual_seed(0)
    ref = torch.rand(300, 3, generator=gen)
    ref = torch.cat([ref, ref[:50]])                          # exact duplicates
    query = torch.cat([torch.rand(2000, 3, generator=gen) * 1.4 - 0.2, ref[:20]])
    i1, d1 = three_nn_kdtree(query, ref)
    i2, d2 = three_nn_brute(query, ref, chunk_pairs=5000)
    torch.testing.assert_close(d1, d2, rtol=0, atol=0)
    same_point = (ref[i1] == ref[i2]).all(dim=-1)             # ties among duplicates may swap indices
    assert bool(same_point.all())
    with pytest.raises(ValueError):
        three_nn_brute(query, ref[:2])


def test_bn_folding_matches_eval_forward():
    from o2o_core.models.layers import shared_mlp

    torch.manual_seed(0)
    mlp = shared_mlp([6, 8, 4])
    for m in mlp:
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.uniform_(-1, 1)
            m.running_var.uniform_(0.5, 2)
            m.weight.data.uniform_(0.5, 2)
            m.bias.data.uniform_(-1, 1)
    mlp.eval()
    x = torch.randn(50, 6)
    y = x
    for w, b in fold_shared_mlp(mlp):
        y = torch.relu(y @ w.t() + b)
    torch.testing.assert_close(y, mlp(x), atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError):
        fold_shared_mlp(torch.nn.Sequential(torch.nn.Linear(2, 2)))


def test_suggestions_carry_the_tasks_approach_direction():
    rng = np.random.default_rng(0)
    scene = rng.uniform(-0.3, 0.3, (50, 3))
    obj = rng.uniform(-0.03, 0.03, (40, 3))
    for task, want in (("placement", [0, 0, -1]), ("fitting", [0, 0, -1]), ("pushing", [1, 0, 0]),
                       ("stacking", [0, 0, -1])):
        assert get_task(task).approach == tuple(float(v) for v in want)
        out = make_suggestions(task, scene, obj, np.arange(5), np.linspace(0.9, 0.5, 5), np.zeros(5), top_k=3,
                               min_distance=0.0)
        assert len(out) == 3 and all(np.array_equal(s.approach, want) for s in out)


def test_a_start_pose_that_intersects_the_scan_is_never_suggested():
    """A table (z = 0) with a box standing on it: the best-scored candidate sits so close to
    the box that the acting object, hovering above it, would start inside the box."""
    rng = np.random.default_rng(1)
    table = np.c_[rng.uniform(-0.5, 0.5, (4000, 2)), np.zeros(4000)]
    box = np.c_[rng.uniform(0.10, 0.20, (600, 2)), rng.uniform(0.0, 0.15, 600)]   # 10 x 10 x 15 cm
    scene = np.r_[table, box, [[0.08, 0.15, 0.0], [-0.3, -0.3, 0.0]]]
    near, free = len(scene) - 2, len(scene) - 1       # 2 cm beside the box / open table
    obj = np.c_[rng.uniform(-0.05, 0.05, (300, 2)), rng.uniform(-0.04, 0.04, 300)]  # 10 x 10 x 8 cm
    stats = {}
    out = make_suggestions("placement", scene, obj, np.array([near, free]), np.array([0.9, 0.5]),
                           np.zeros(2), top_k=2, min_distance=0.0, stats=stats)
    assert [s.point_index for s in out] == [free] and stats["start_collisions"] == 1
    # with the check off, the colliding one comes first; the table under the object never counts
    unchecked = make_suggestions("placement", scene, obj, np.array([near, free]), np.array([0.9, 0.5]),
                                 np.zeros(2), top_k=2, min_distance=0.0, start_clearance=None)
    assert [s.point_index for s in unchecked] == [near, free]
    # stacking starts *on* the ground: the ground points at its bottom face do not count
    ground_stats = {}
    on_ground = make_suggestions("stacking", scene, obj, np.array([free]), np.array([0.5]), np.zeros(1),
                                 top_k=1, stats=ground_stats)
    assert len(on_ground) == 1 and ground_stats["start_collisions"] == 0
    # turning the object by the suggested yaw changes its box: a long object turned along
    # the gap between two walls fits, across it does not
    walls = np.r_[np.c_[rng.uniform(-0.3, 0.3, 500), np.full(500, -0.06), rng.uniform(0, 0.2, 500)],
                  np.c_[rng.uniform(-0.3, 0.3, 500), np.full(500, 0.06), rng.uniform(0, 0.2, 500)],
                  [[0.0, 0.0, 0.0]]]
    long_obj = np.c_[rng.uniform(-0.15, 0.15, 300), rng.uniform(-0.03, 0.03, 300), rng.uniform(-0.03, 0.03, 300)]
    along = make_suggestions("placement", walls, long_obj, np.array([len(walls) - 1]), np.array([0.9]),
                             np.array([0.0]), top_k=1)
    across = make_suggestions("placement", walls, long_obj, np.array([len(walls) - 1]), np.array([0.9]),
                              np.array([np.pi / 2]), top_k=1)
    assert len(along) == 1 and across == []


def test_smoothing_picks_the_plateau_over_a_one_point_spike():
    """A flat table scored 0.1 everywhere but for a one-point spike (0.95) and, 30 cm away, a
    broad plateau scored 0.8: the spike is the maximum, the plateau the robust pick."""
    from o2o_core.inference.poses import smoothed_scores

    g = np.stack(np.meshgrid(np.arange(-0.3, 0.3001, 0.01), np.arange(-0.3, 0.3001, 0.01)), -1).reshape(-1, 2)
    scene = np.c_[g, np.zeros(len(g))]
    heat = np.full(len(scene), 0.1)
    spike = int(np.argmin(np.linalg.norm(scene - [-0.15, 0.0, 0.0], axis=1)))
    heat[spike] = 0.95
    plateau = np.linalg.norm(scene - [0.15, 0.0, 0.0], axis=1) < 0.06
    heat[plateau] = 0.8
    centre = int(np.argmin(np.linalg.norm(scene - [0.15, 0.0, 0.0], axis=1)))
    cands = np.arange(len(scene))
    obj = np.c_[np.random.default_rng(0).uniform(-0.02, 0.02, (50, 2)), np.zeros(50)]

    def top(rank):
        out = make_suggestions("placement", scene, obj, cands, heat, np.zeros(len(scene)), top_k=1,
                               min_distance=0.05, rank_score=rank, start_clearance=None)
        return out[0]

    assert top(None).point_index == spike                     # no smoothing: the spike
    smooth = smoothed_scores(scene, heat, scene[cands], 0.03)
    best = top(smooth)
    assert plateau[best.point_index]                          # smoothed: inside the plateau
    assert best.score == pytest.approx(0.8)                   # the published score is the point's own
    assert smooth[spike] < 0.2 and smooth[centre] == pytest.approx(0.8)
    # min_score still tests the own score: above 0.8, only the spike qualifies, smoothed or not
    out = make_suggestions("placement", scene, obj, cands, heat, np.zeros(len(scene)), top_k=1,
                           min_distance=0.05, min_score=0.9, rank_score=smooth, start_clearance=None)
    assert [s.point_index for s in out] == [spike]
    with pytest.raises(ValueError):
        smoothed_scores(scene, heat, scene[:3], 0.0)
