"""metrics.bootstrap_ap_se: the bootstrap standard error of one evaluation's AP."""

import itertools
import math

import numpy as np
import pytest

from o2o_core.evaluation.metrics import average_precision, bootstrap_ap_se


def test_it_matches_the_exact_bootstrap_distribution_of_a_small_case():
    """Every one of the 4**4 equally likely resamples of 4 trials, enumerated: the draws'
    standard deviation converges to that distribution's (draws without a positive left out)."""
    scores, labels = np.array([0.9, 0.6, 0.4, 0.2]), np.array([1, 0, 1, 0])
    aps = [average_precision(scores[list(rows)], labels[list(rows)])
           for rows in itertools.product(range(4), repeat=4)]
    exact = np.std([a for a in aps if not math.isnan(a)])
    assert exact > 0.1
    assert bootstrap_ap_se(scores, labels, draws=20000, seed=3) == pytest.approx(exact, rel=0.03)


def test_a_perfect_ranking_has_no_error_and_the_draws_are_seeded():
    assert bootstrap_ap_se([0.9, 0.8, 0.1, 0.2], [1, 1, 0, 0], draws=50) == 0.0
    rng = np.random.default_rng(0)
    labels = (rng.random(300) < 0.2).astype(int)
    scores = rng.random(300) + 0.3 * labels
    se = bootstrap_ap_se(scores, labels, draws=200, seed=5)
    assert se == bootstrap_ap_se(scores, labels, draws=200, seed=5)
    assert se != bootstrap_ap_se(scores, labels, draws=200, seed=6)
    assert 0.01 < se < 0.1


def test_undefined_cases_are_nan():
    assert math.isnan(bootstrap_ap_se([0.3, 0.7], [0, 0]))            # no positive in any draw
    assert math.isnan(bootstrap_ap_se([], []))
    assert math.isnan(bootstrap_ap_se([0.3, 0.7], [1, 0], draws=1))    # one draw: no spread
