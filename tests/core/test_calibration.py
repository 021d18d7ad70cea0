"""Calibrated scores (o2o_core/inference/calibration.py): the fits, monotonicity, ECE, the sidecar.

Borderline cases built in: raw scores with exact ties and near-ties (1e-9 .. 1e-12 apart)
inside a block that the isotonic fit pools (a step-function isotonic would tie them and
change AP); a training rate q other than 0.5 (a prior shift that forgot q would still pass
at q = 0.5); a sidecar fitted for other weights.
"""

import json

import numpy as np
import pytest

from o2o_core.evaluation.metrics import average_precision, roc_auc
from o2o_core.inference.calibration import (
    Calibration,
    CalibrationError,
    ece_change_interval,
    expected_calibration_error,
    find_calibration,
    fit_calibration,
    fit_isotonic,
    fit_prior,
    fit_temperature,
    load_calibration,
    log_loss,
    logit,
    save_calibration,
    sidecar_path,
    sigmoid,
)


def _pooling_fit_data():
    """Logits on [-3, 3]: failures below -1, successes above 1, alternating in between, so
    the isotonic fit pools the whole middle into one block."""
    z = np.linspace(-3.0, 3.0, 61)
    y = np.where(z < -1, 0, np.where(z > 1, 1, np.arange(61) % 2))
    return z, y


def _ties_and_near_ties():
    """Raw probabilities [T] with exact ties and near-ties, and labels [T] whose AP depends on
    the near-ties staying apart (the higher of each near-tie is the success)."""
    base = sigmoid(np.array([2.5, 0.3, 0.3, -0.3, 0.1, -0.1, -2.5, 0.0, 0.0, -4.0, 4.5, 5.0]))
    near = np.array([base[1] + 1e-9, base[4] + 1e-12, base[5] - 1e-10])
    scores = np.r_[base, near]                  # -4, 4.5, 5: beyond the outer knots of the fit
    labels = np.array([1, 1, 0, 0, 0, 1, 0, 1, 0, 0, 1, 1, 1, 1, 0])
    return scores, labels


def _fits():
    z, y = _pooling_fit_data()
    return {"prior": fit_prior(z, y), "prior_q": fit_prior(z, y, training_rate=0.2),
            "temperature": fit_temperature(z, y), "isotonic": fit_isotonic(z, y),
            "sharp": Calibration("temperature", {"a": 3.0, "b": -1.0}, 0.3),
            "flat": Calibration("temperature", {"a": 0.2, "b": 0.5}, 0.3)}


def test_the_isotonic_fit_pools_the_middle_block():
    """The constructed case really is borderline: the PAV blocks pool many raw scores."""
    z, y = _pooling_fit_data()
    cal = fit_isotonic(z, y)
    assert len(cal.params["x"]) < 25                      # 61 distinct logits, far fewer blocks
    middle = (np.asarray(cal.params["x"]) > -1) & (np.asarray(cal.params["x"]) < 1)
    assert middle.sum() <= 2


@pytest.mark.parametrize("name", ["prior", "prior_q", "temperature", "isotonic", "sharp", "flat"])
def test_calibration_keeps_the_ranking_its_ties_and_every_ap(name):
    cal = _fits()[name]
    raw, labels = _ties_and_near_ties()
    out = cal.apply(raw)
    order = np.argsort(-raw, kind="stable")
    assert np.array_equal(order, np.argsort(-out, kind="stable"))
    # exactly the same ties: equal raw scores stay equal, distinct ones stay distinct
    assert np.array_equal(np.diff(raw[order]) == 0, np.diff(out[order]) == 0)
    assert average_precision(out, labels) == average_precision(raw, labels)
    assert roc_auc(out, labels) == roc_auc(raw, labels)
    assert not np.allclose(out, raw)                      # it did change the scores


def test_a_step_function_isotonic_would_tie_the_near_ties():
    """What the test above guards against: the plain isotonic step (one score per pooled
    block) ties the middle block's scores, and AP changes."""
    z, y = _pooling_fit_data()
    cal = fit_isotonic(z, y)
    raw, labels = _ties_and_near_ties()
    x, g = np.asarray(cal.params["x"]), np.asarray(cal.params["g"])
    step = sigmoid(g[np.clip(np.searchsorted(x, logit(raw)), 0, len(g) - 1)])
    assert average_precision(step, labels) != average_precision(raw, labels)


@pytest.mark.parametrize("q", [0.5, 0.2])
def test_prior_shift_maps_the_training_rate_to_the_natural_rate(q):
    labels = np.r_[np.ones(30), np.zeros(120)]            # pi = 0.2
    cal = fit_prior(np.zeros(150), labels, training_rate=q)
    assert cal.positive_rate == pytest.approx(0.2)
    assert cal.apply(np.array([q]))[0] == pytest.approx(0.2, abs=1e-12)
    # Bayes' rule for the whole range: odds' = odds x (pi / (1 - pi)) / (q / (1 - q))
    p = np.array([0.01, 0.3, 0.5, 0.9, 0.999])
    odds = p / (1 - p) * (0.2 / 0.8) / (q / (1 - q))
    np.testing.assert_allclose(cal.apply(p), odds / (1 + odds), rtol=1e-12)


def test_temperature_fit_recovers_a_known_scaling():
    rng = np.random.default_rng(0)
    truth = rng.normal(-2.0, 2.0, 20000)
    labels = (rng.random(truth.size) < sigmoid(truth)).astype(int)
    raw = 0.5 * truth + 1.0                               # so a = 2, b = -2 undoes it
    cal = fit_temperature(raw, labels)
    assert cal.params["a"] == pytest.approx(2.0, rel=0.05)
    assert cal.params["b"] == pytest.approx(-2.0, abs=0.1)
    with pytest.raises(ValueError, match="a = "):
        fit_temperature(-raw, labels)                     # scores that rank failures first


def test_fits_refuse_trials_without_positives():
    with pytest.raises(ValueError, match="no positive"):
        fit_prior(np.zeros(10), np.zeros(10))
    with pytest.raises(ValueError, match="no negative"):
        fit_temperature(np.zeros(10), np.ones(10))


def test_auto_picks_the_method_of_least_cross_validated_log_loss():
    rng = np.random.default_rng(1)
    truth = rng.normal(-1.5, 2.0, 4000)
    labels = (rng.random(truth.size) < sigmoid(truth)).astype(int)
    scenes = np.arange(truth.size) // 10
    shifted = fit_calibration(truth + 1.5, labels, scenes)       # a pure prior-type shift: a = 1
    assert shifted.selection["cv_log_loss"]["none"] > min(v for k, v in shifted.selection["cv_log_loss"].items()
                                                          if k != "none")
    cv = shifted.selection["cv_log_loss"]
    assert shifted.method == min(("prior", "temperature", "isotonic"), key=lambda m: cv[m])
    scaled = fit_calibration(0.4 * truth, labels, scenes)        # too flat: only a slope fixes it
    assert scaled.method in ("temperature", "isotonic")
    assert scaled.selection["cv_log_loss"]["prior"] > scaled.selection["cv_log_loss"]["temperature"]


def test_ece_of_a_calibrated_sample_is_near_zero_and_of_a_shifted_one_is_not():
    rng = np.random.default_rng(2)
    p = rng.random(200000)
    y = (rng.random(p.size) < p).astype(int)
    assert expected_calibration_error(p, y) < 0.005
    assert expected_calibration_error(p, y, binning="mass") < 0.005
    shifted = np.clip(p + 0.1, 0, 1)
    assert expected_calibration_error(shifted, y) > 0.08
    assert expected_calibration_error(shifted, y, binning="mass") > 0.08


def test_ece_hand_computed():
    p = np.array([0.1, 0.1, 0.9, 0.9, 1.0])               # 1.0 lands in the last bin
    y = np.array([0, 1, 1, 1, 1])
    # bin 1: mean 0.1, rate 0.5 (2 trials); bin 14: mean (0.9 + 0.9 + 1) / 3, rate 1 (3 trials)
    expected = 2 / 5 * 0.4 + 3 / 5 * abs(2.8 / 3 - 1)
    assert expected_calibration_error(p, y) == pytest.approx(expected, abs=1e-12)
    assert log_loss([0.5, 0.5], [0, 1]) == pytest.approx(np.log(2))


def test_ece_change_interval_is_paired_by_scene():
    rng = np.random.default_rng(3)
    p = rng.random(3000)
    y = (rng.random(p.size) < p).astype(int)
    scenes = np.arange(p.size) // 10
    worse = np.clip(p + 0.15, 0, 1)
    out = ece_change_interval(worse, p, y, scenes, draws=200)
    assert out["change"][1] < 0 and out["scenes"] == 300      # calibrating clearly lowered it
    assert out["before"][0] > out["after"][1]


@pytest.mark.parametrize("name", ["prior", "temperature", "isotonic"])
def test_sidecar_round_trip_gives_identical_scores(tmp_path, name):
    cal = _fits()[name]
    cal = Calibration(**{**cal.__dict__, "task": "placement", "weights_sha256": "ab" * 32,
                         "fitted_on": {"split": "train_cat_test_shape", "trials": 61}})
    path = save_calibration(cal, sidecar_path(tmp_path / "w.safetensors"))
    assert path == tmp_path / "w.calibration.json"
    back = load_calibration(path)
    assert back == cal
    raw = np.r_[_ties_and_near_ties()[0], 0.0, 1.0, 1e-300]
    assert np.array_equal(back.apply(raw), cal.apply(raw))
    z = np.linspace(-40, 40, 1001)
    assert np.array_equal(back.apply(z, logits=True), cal.apply(z, logits=True))


def test_sidecar_paths_and_bad_sidecars(tmp_path):
    assert sidecar_path(tmp_path / "run" / "checkpoint.safetensors") == tmp_path / "run" / "checkpoint.calibration.json"
    assert sidecar_path(tmp_path / "w.json") == tmp_path / "w.calibration.json"
    (tmp_path / "run").mkdir()
    assert sidecar_path(tmp_path / "run") == tmp_path / "run" / "checkpoint.calibration.json"
    assert find_calibration(tmp_path / "none.safetensors") is None
    cal = Calibration("prior", {"shift": -1.0}, 0.2, task="placement", weights_sha256="aa" * 32)
    save_calibration(cal, sidecar_path(tmp_path / "w.safetensors"))
    assert find_calibration(tmp_path / "w.safetensors", "aa" * 32, "placement") == cal
    with pytest.raises(CalibrationError, match="fitted for weights"):
        find_calibration(tmp_path / "w.safetensors", "bb" * 32)
    with pytest.raises(CalibrationError, match="placement model, not pushing"):
        find_calibration(tmp_path / "w.safetensors", "aa" * 32, "pushing")
    data = json.loads((tmp_path / "w.calibration.json").read_text())
    data["params"] = {"a": -1.0, "b": 0.0}
    data["method"] = "temperature"
    (tmp_path / "w.calibration.json").write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match="a > 0"):
        load_calibration(tmp_path / "w.calibration.json")
    with pytest.raises(CalibrationError, match="strictly increasing"):
        Calibration("isotonic", {"x": [0.0, 0.0], "g": [0.0, 1.0]}, 0.5)


def test_torch_tensors_come_back_as_tensors_of_their_dtype():
    import torch

    cal = Calibration("temperature", {"a": 0.5, "b": -1.0}, 0.2)
    z = torch.linspace(-5, 5, 11, dtype=torch.float32)
    out = cal.apply(z, logits=True)
    assert isinstance(out, torch.Tensor) and out.dtype == torch.float32
    np.testing.assert_allclose(out.numpy(), sigmoid(0.5 * z.double().numpy() - 1.0), rtol=1e-6)
