"""The paper's metrics (sec. 6.2): F-score and average precision at success threshold 0.5.

Scores are predicted success probabilities in [0, 1] (sigmoid of the logits); labels
are the simulated outcomes (1 success, 0 failure).  A trial is predicted successful when
its score is *greater than* the threshold (reference eval: ``score > true_thres``).

Average precision is the step-wise area under the precision-recall curve over every
distinct score (the definition of scikit-learn's ``average_precision_score``):
``AP = sum_k (R_k - R_{k-1}) P_k`` with thresholds at the distinct scores in decreasing
order; tied scores form one step.

Used by training-time validation, ``o2o eval`` and the bf16 check (numpy only).
"""

from __future__ import annotations

import math

import numpy as np


def _check(scores, labels) -> tuple[np.ndarray, np.ndarray]:
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    labels = np.asarray(labels).reshape(-1)
    if scores.shape != labels.shape:
        raise ValueError(f"scores {scores.shape} and labels {labels.shape} differ in shape")
    if not np.isin(labels, (0, 1)).all():
        raise ValueError("labels must be 0 or 1")
    if not np.isfinite(scores).all():
        raise ValueError("scores must be finite")
    return scores, labels.astype(np.int64)


def average_precision(scores, labels) -> float:
    """AP of ``scores`` [T] against 0/1 ``labels`` [T]; NaN when there is no positive."""
    scores, labels = _check(scores, labels)
    positives = int(labels.sum())
    if positives == 0:
        return math.nan
    order = np.argsort(-scores, kind="mergesort")
    sorted_scores, sorted_labels = scores[order], labels[order]
    last_of_each_score = np.r_[np.flatnonzero(np.diff(sorted_scores)), len(sorted_scores) - 1]
    true_pos = np.cumsum(sorted_labels)[last_of_each_score]
    predicted = last_of_each_score + 1
    precision = true_pos / predicted
    recall = true_pos / positives
    recall_steps = np.diff(np.r_[0.0, recall])
    return float(np.sum(recall_steps * precision))


def confusion(scores, labels, threshold: float = 0.5) -> dict[str, int]:
    """Counts tp, fp, tn, fn with "predicted success" = ``score > threshold``."""
    scores, labels = _check(scores, labels)
    predicted = scores > threshold
    truth = labels == 1
    return {"tp": int(np.sum(predicted & truth)), "fp": int(np.sum(predicted & ~truth)),
            "tn": int(np.sum(~predicted & ~truth)), "fn": int(np.sum(~predicted & truth))}


def f_score(scores, labels, threshold: float = 0.5) -> float:
    """F1 of the success class at ``threshold``; 0 when nothing is predicted or true."""
    c = confusion(scores, labels, threshold)
    denominator = 2 * c["tp"] + c["fp"] + c["fn"]
    return 0.0 if denominator == 0 else 2 * c["tp"] / denominator


def binary_metrics(scores, labels, threshold: float = 0.5) -> dict:
    """Everything the tables and logs report, as plain floats/ints.

    Returns:
        dict(ap, f_score, precision, recall, accuracy, tp, fp, tn, fn, count, positives,
        threshold); rates are fractions in [0, 1] (NaN where undefined).
    """
    scores, labels = _check(scores, labels)
    c = confusion(scores, labels, threshold)
    count = len(labels)
    predicted_pos = c["tp"] + c["fp"]
    true_pos = c["tp"] + c["fn"]
    return {
        "ap": average_precision(scores, labels),
        "f_score": f_score(scores, labels, threshold),
        "precision": c["tp"] / predicted_pos if predicted_pos else math.nan,
        "recall": c["tp"] / true_pos if true_pos else math.nan,
        "accuracy": (c["tp"] + c["tn"]) / count if count else math.nan,
        **c, "count": count, "positives": true_pos, "threshold": float(threshold),
    }


def bootstrap_ap_se(scores, labels, draws: int = 200, seed: int = 0) -> float:
    """Bootstrap standard error of the AP of ``scores`` [T] against 0/1 ``labels`` [T].

    The standard deviation (ddof 1) of :func:`average_precision` over ``draws`` resamples
    of the T trials with replacement; draw d picks ``rng.integers(0, T, T)`` of
    ``numpy.random.default_rng(seed)`` (the draw rule of the results summary's intervals).
    A draw without a positive is left out; NaN when fewer than two draws remain.
    """
    scores, labels = _check(scores, labels)
    rng = np.random.default_rng(seed)
    count = len(labels)
    aps = np.array([average_precision(scores[rows], labels[rows])
                    for rows in (rng.integers(0, count, count) for _ in range(int(draws)))] if count else [])
    aps = aps[np.isfinite(aps)]
    return float(np.std(aps, ddof=1)) if len(aps) > 1 else math.nan
