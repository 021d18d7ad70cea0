"""ROC-AUC and the rate-matched AP (o2o_core.evaluation.metrics) against closed forms on small hand-made
cases and against brute-force definitions (no scikit-learn), and their bootstrap forms."""

import math

import numpy as np
import pytest
from helpers.metric_cases import FIXED

from o2o_core.evaluation.bootstrap import bootstrap_ap_difference, bootstrap_difference, resample
from o2o_core.evaluation.metrics import (
    average_precision,
    negative_weight,
    ranking_metrics,
    rate_matched_average_precision,
    resampled_average_precision,
    resampled_roc_auc,
    roc_auc,
)


def pairwise_auc(scores, labels):
    """AUC by its definition: over every (positive, negative) pair, 1 when the positive is
    scored higher, 1/2 on a tie.  O(P N), no sorting."""
    pos = [s for s, y in zip(scores, labels) if y == 1]
    neg = [s for s, y in zip(scores, labels) if y == 0]
    wins = sum((p > n) + 0.5 * (p == n) for p in pos for n in neg)
    return wins / (len(pos) * len(neg))


def reference_rate_matched_ap(scores, labels, pi_ref):
    """The rate-matched AP by its meaning: the mean, over positives i, of the precision a
    split of positive rate pi_ref would show at the threshold s_i, from the true- and
    false-positive rates there: pi_ref TPR / (pi_ref TPR + (1 - pi_ref) FPR).  O(T^2)."""
    pos = sum(labels)
    neg = len(labels) - pos
    precisions = []
    for s_i, y_i in zip(scores, labels):
        if y_i != 1:
            continue
        tpr = sum(1 for s, y in zip(scores, labels) if y == 1 and s >= s_i) / pos
        fpr = sum(1 for s, y in zip(scores, labels) if y == 0 and s >= s_i) / neg
        precisions.append(pi_ref * tpr / (pi_ref * tpr + (1 - pi_ref) * fpr))
    return sum(precisions) / len(precisions)


def test_auc_closed_forms():
    assert roc_auc([0.9, 0.8, 0.2, 0.1], [1, 1, 0, 0]) == 1.0            # perfect ranking
    assert roc_auc([0.9, 0.8, 0.2, 0.1], [0, 0, 1, 1]) == 0.0            # reversed
    assert roc_auc([0.5, 0.5], [1, 0]) == 0.5                            # a tie counts half
    # pairs: (.9,.5) 1, (.9,.1) 1, (.5,.5) 1/2, (.5,.1) 1  ->  3.5 / 4
    assert roc_auc([0.9, 0.5, 0.5, 0.1], [1, 1, 0, 0]) == pytest.approx(0.875, abs=1e-15)
    assert roc_auc([0.3] * 6, [1, 0, 0, 1, 0, 0]) == 0.5                 # all tied
    assert math.isnan(roc_auc([0.2, 0.7], [1, 1]))                       # all positive
    assert math.isnan(roc_auc([0.2, 0.7], [0, 0]))                       # all negative


@pytest.mark.parametrize("scores,labels", FIXED)
def test_auc_is_the_pairwise_definition(scores, labels):
    assert roc_auc(scores, labels) == pytest.approx(pairwise_auc(scores, labels), abs=1e-12)


def test_auc_on_random_tied_scores():
    rng = np.random.default_rng(3)
    for _ in range(20):
        labels = (rng.random(60) < 0.3).astype(int)
        labels[:2] = (0, 1)
        scores = np.round(rng.random(60) + 0.2 * labels, 1)      # one decimal: many ties
        assert roc_auc(scores, labels) == pytest.approx(pairwise_auc(scores, labels), abs=1e-12)


def test_the_negative_weight_is_the_formula():
    assert negative_weight(0.5, 0.5) == 1.0
    # pi = 0.2 on the split, pi_ref = 0.5: a negative counts (0.2/0.8) (0.5/0.5) = 1/4
    assert negative_weight(0.2, 0.5) == pytest.approx(0.25)
    assert negative_weight(0.5, 0.2) == pytest.approx(4.0)
    for bad in (0.0, 1.0, -0.1, 1.5):
        with pytest.raises(ValueError):
            negative_weight(0.3, bad)


@pytest.mark.parametrize("scores,labels", FIXED)
def test_rate_matched_ap_at_the_splits_own_rate_is_ap(scores, labels):
    pi = sum(labels) / len(labels)
    assert rate_matched_average_precision(scores, labels, pi) == pytest.approx(average_precision(scores, labels),
                                                                               abs=1e-12)


def test_rate_matched_ap_differs_from_ap_as_the_formula_says():
    # pi = 1/2.  At pi_ref = 0.2 a negative counts w = (0.5/0.5)(0.8/0.2) = 4:
    # positive at 0.9: TP 1, FP 0 -> precision 1; positive at 0.7: TP 2, FP 1 -> 2 / (2 + 4) = 1/3
    scores, labels = [0.9, 0.8, 0.7, 0.6], [1, 0, 1, 0]
    assert average_precision(scores, labels) == pytest.approx(0.5 * 1 + 0.5 * 2 / 3)
    assert rate_matched_average_precision(scores, labels, 0.2) == pytest.approx(0.5 * 1 + 0.5 * 1 / 3, abs=1e-15)
    # at pi_ref = 0.8: w = 1/4, precision 2 / (2 + 1/4) = 8/9 at the second positive
    assert rate_matched_average_precision(scores, labels, 0.8) == pytest.approx(0.5 + 0.5 * 8 / 9, abs=1e-15)


def test_rate_matched_ap_closed_forms():
    perfect, reversed_ = [0.9, 0.8, 0.2, 0.1], [0.1, 0.2, 0.8, 0.9]
    labels = [1, 1, 0, 0]
    for pi_ref in (0.05, 0.3, 0.9):
        assert rate_matched_average_precision(perfect, labels, pi_ref) == 1.0
        # everything tied: one step at TPR = FPR = 1, precision = pi_ref (a random ranking's AP)
        assert rate_matched_average_precision([0.4] * 4, labels, pi_ref) == pytest.approx(pi_ref, abs=1e-15)
        # reversed: the positives come after both negatives, TPR 1/2 and 1 at FPR 1
        want = 0.5 * (pi_ref * 0.5 / (pi_ref * 0.5 + (1 - pi_ref))) + 0.5 * pi_ref
        assert rate_matched_average_precision(reversed_, labels, pi_ref) == pytest.approx(want, abs=1e-15)
    assert math.isnan(rate_matched_average_precision([0.2, 0.7], [0, 0], 0.3))     # no positive
    assert rate_matched_average_precision([0.2, 0.7], [1, 1], 0.3) == 1.0          # no negative to weigh


def test_rate_matched_ap_is_its_tpr_fpr_meaning_on_random_cases():
    rng = np.random.default_rng(8)
    for _ in range(20):
        labels = (rng.random(50) < 0.15).astype(int)
        labels[:2] = (0, 1)
        scores = np.round(rng.random(50) + 0.3 * labels, 1)
        for pi_ref in (0.1, 0.5):
            assert rate_matched_average_precision(scores, labels, pi_ref) == pytest.approx(
                reference_rate_matched_ap(scores, labels, pi_ref), abs=1e-12)


def test_ranking_metrics_names_its_inputs():
    m = ranking_metrics([0.9, 0.8, 0.7, 0.6], [1, 0, 1, 0], 0.2)
    assert m == {"auc": pytest.approx(0.75), "rate_matched_ap": pytest.approx(2 / 3), "positive_rate": 0.5,
                 "reference_rate": 0.2}
    assert math.isnan(ranking_metrics([0.1, 0.2], [0, 1], None)["rate_matched_ap"])


def test_resampled_forms_equal_the_metrics_of_the_resampled_trials():
    rng = np.random.default_rng(5)
    labels = (rng.random(200) < 0.2).astype(int)
    scores = np.round(labels * 0.3 + rng.random(200), 1)
    rows = [rng.integers(0, 200, 200) for _ in range(15)] + [np.flatnonzero(labels == 0)[:5].repeat(3)]
    counts = np.stack([np.bincount(r, minlength=200) for r in rows])        # last draw: negatives only
    auc = resampled_roc_auc(scores, labels, counts)
    matched = resampled_average_precision(scores, labels, counts, 0.4)
    plain = resampled_average_precision(scores, labels, counts)
    for d, r in enumerate(rows[:-1]):
        assert auc[d] == pytest.approx(pairwise_auc(scores[r], labels[r]), abs=1e-12)
        # each draw is weighted by its own positive rate
        assert matched[d] == pytest.approx(rate_matched_average_precision(scores[r], labels[r], 0.4), abs=1e-12)
        assert plain[d] == pytest.approx(average_precision(scores[r], labels[r]), abs=1e-12)
    assert np.isnan(auc[-1]) and np.isnan(matched[-1]) and np.isnan(plain[-1])


def test_the_ap_interval_is_the_percentile_of_the_paired_resampled_differences():
    """The bootstrap written out: draw d resamples rows ``rng.integers(0, T, T)``; the interval
    is the 2.5 / 97.5 percentile of AP(a[rows]) - AP(b[rows]) (points)."""
    rng = np.random.default_rng(1)
    labels = (rng.random(120) < 0.3).astype(int)
    a, b = labels + rng.normal(0, 0.8, 120), labels + rng.normal(0, 1.2, 120)
    draws = np.random.default_rng(4)
    diffs = []
    for _ in range(60):
        r = draws.integers(0, 120, 120)
        diffs.append(100 * (average_precision(a[r], labels[r]) - average_precision(b[r], labels[r])))
    want = np.nanpercentile(diffs, [2.5, 97.5])
    assert bootstrap_ap_difference(a, b, labels, draws=60, seed=4) == pytest.approx(tuple(want), abs=1e-9)
    draws = np.random.default_rng(4)
    diffs = [100 * (pairwise_auc(a[r], labels[r]) - pairwise_auc(b[r], labels[r]))
             for r in (draws.integers(0, 120, 120) for _ in range(60))]
    assert bootstrap_difference(a, b, labels, "auc", None, 60, 4) == pytest.approx(
        tuple(np.percentile(diffs, [2.5, 97.5])), abs=1e-9)


def test_auc_margin_interval_brackets_a_clear_difference_and_is_zero_for_the_same_scores():
    rng = np.random.default_rng(0)
    labels = (rng.random(400) < 0.3).astype(int)
    good, bad = labels + rng.normal(0, 0.5, 400), rng.normal(0, 1, 400)
    for metric, rate in (("auc", None), ("rate_matched_ap", 0.1)):
        lo, hi = bootstrap_difference(good, bad, labels, metric, rate, draws=200)
        assert 0 < lo < hi
        assert bootstrap_difference(good, good, labels, metric, rate, draws=30) == (0.0, 0.0)


def test_resample_without_a_reference_leaves_the_rate_matched_ap_undefined():
    out = resample({"m": [0.1, 0.9, 0.4]}, [0, 1, 1], ("auc", "rate_matched_ap"), None, draws=5)
    assert out["m"]["auc"].shape == (5,) and np.isnan(out["m"]["rate_matched_ap"]).all()
