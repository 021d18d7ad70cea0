"""The Predictor publishes calibrated scores when its weights have a calibration sidecar
(heatmap, seed and best scores, suggestions, ``min_score``) and raw scores when they do not.

Borderline case built in: a ``min_score`` between the best calibrated and the best raw
suggestion score, so comparing ``min_score`` with the raw score returns a suggestion.
"""

import numpy as np
import pytest

from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.random_model import calibrate_logits, randomised_model
from o2o_core.benchmarks.scene import mug_cloud, table_scan
from o2o_core.inference import Predictor
from o2o_core.inference.calibration import (
    Calibration,
    CalibrationError,
    save_calibration,
    sidecar_path,
)
from o2o_core.models.checkpoint import read_checkpoint_meta, save_checkpoint

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def scene():
    xyz, normals = table_scan(TINY.n_scene, items=3, seed=1, dense=60000)
    return xyz, normals, mug_cloud(TINY.n_object, seed=1)


@pytest.fixture(scope="module")
def weights(tmp_path_factory, scene):
    """A tiny placement checkpoint whose logits are spread, and a prior shift to pi = 0.05 for it."""
    model = randomised_model("ours", TINY, "placement", seed=0)
    pred = Predictor(model, device="cpu", seed_chunk=5)
    calibrate_logits(model, pred.predict(scene[0], scene[2], scene_normals=scene[1]).seed_logits)
    path, _ = save_checkpoint(tmp_path_factory.mktemp("cal") / "w", model)
    cal = Calibration("prior", {"shift": float(np.log(0.05 / 0.95))}, 0.05, task="placement",
                      weights_sha256=read_checkpoint_meta(path)["weights_sha256"])
    return path, cal


def _predict(pred, scene, **kw):
    xyz, normals, obj = scene
    return pred.predict(xyz, obj, scene_normals=normals, yaw_samples=2, **kw)


def test_weights_without_a_sidecar_publish_raw_scores(weights, scene):
    path, _ = weights
    assert not sidecar_path(path).exists()
    pred = Predictor.from_checkpoint(path, device="cpu", seed_chunk=5)
    assert pred.calibration is None
    res = _predict(pred, scene)
    plain = _predict(Predictor(pred.model, device="cpu", seed_chunk=5), scene)
    assert np.array_equal(res.heatmap, plain.heatmap) and np.array_equal(res.best_scores, plain.best_scores)
    raw = 1 / (1 + np.exp(-res.seed_logits.astype(np.float64)))                       # [Y, k]
    np.testing.assert_allclose(res.best_scores, raw.max(axis=0), atol=1e-6)


def test_a_sidecar_is_loaded_and_every_published_score_is_calibrated(weights, scene, tmp_path):
    path, cal = weights
    side = save_calibration(cal, sidecar_path(path))
    try:
        pred = Predictor.from_checkpoint(path, device="cpu", seed_chunk=5)
        raw_pred = Predictor.from_checkpoint(path, device="cpu", seed_chunk=5, calibration=None)
    finally:
        side.unlink()
    assert pred.calibration == cal and raw_pred.calibration is None
    res, raw = _predict(pred, scene), _predict(raw_pred, scene)
    # seed and best scores: exactly the calibration of the raw seed logits
    expected = cal.apply(res.seed_logits.astype(np.float64), logits=True).astype(np.float32)      # [Y, k]
    assert np.array_equal(res.seed_scores, expected.T)
    assert np.array_equal(res.best_yaw, raw.best_yaw)
    assert np.array_equal(res.best_scores, expected[np.argmax(raw.seed_scores.T, axis=0), np.arange(expected.shape[1])])
    # heatmap: the calibration of the raw heatmap (float32 rounding apart), zeros kept
    on = raw.heatmap > 0
    np.testing.assert_allclose(res.heatmap[on], cal.apply(raw.heatmap[on].astype(np.float64)), atol=2e-6)
    assert np.array_equal(res.heatmap == 0, raw.heatmap == 0)
    assert res.heatmap[on].mean() < 0.5 * raw.heatmap[on].mean()        # a real shift, not a no-op
    # the same calibration given in memory gives the same scores: the sidecar round-trips
    memory = _predict(Predictor(pred.model, device="cpu", seed_chunk=5, calibration=cal), scene)
    assert np.array_equal(memory.heatmap, res.heatmap)


def test_min_score_filters_on_the_calibrated_score(weights, scene):
    path, cal = weights
    raw_pred = Predictor.from_checkpoint(path, device="cpu", seed_chunk=5)
    pred = Predictor(raw_pred.model, device="cpu", seed_chunk=5, calibration=cal)
    xyz, _, obj = scene
    res, raw = _predict(pred, scene), _predict(raw_pred, scene)
    keep = res.applicable[res.seed_index]
    best_cal, best_raw = res.best_scores[keep].max(), raw.best_scores[keep].max()
    threshold = float(best_cal + best_raw) / 2                          # above every calibrated score
    assert best_cal < threshold < best_raw
    assert raw_pred.suggest_poses(raw, xyz, obj, min_score=threshold, start_clearance=None)
    assert pred.suggest_poses(res, xyz, obj, min_score=threshold, start_clearance=None) == []
    median = float(np.median(res.best_scores[keep]))
    got = pred.suggest_poses(res, xyz, obj, top_k=50, min_distance=0.0, min_score=median, start_clearance=None)
    assert got and all(s.score >= median for s in got)
    assert len(got) == int((res.best_scores[keep] >= median).sum())      # no NMS: every seed above it
    assert {round(s.score, 6) for s in got} <= {round(float(v), 6) for v in res.best_scores[keep]}


def test_a_stale_or_foreign_sidecar_is_refused(weights):
    path, cal = weights
    stale = Calibration(**{**cal.__dict__, "weights_sha256": "0" * 64})
    side = save_calibration(stale, sidecar_path(path))
    try:
        with pytest.raises(CalibrationError, match="fitted for weights"):
            Predictor.from_checkpoint(path, device="cpu")
    finally:
        side.unlink()
    model = Predictor.from_checkpoint(path, device="cpu", calibration=None).model
    with pytest.raises(ValueError, match="pushing model, not placement"):
        Predictor(model, device="cpu", calibration=Calibration("prior", {"shift": 0.0}, 0.5, task="pushing"))
