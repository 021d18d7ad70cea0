"""The paper's metrics (sec. 6.2): F-score and average precision at success threshold 0.5.

Scores are predicted success probabilities in [0, 1] (sigmoid of the logits); labels
are the simulated outcomes (1 success, 0 failure).  A trial is predicted successful when
its score is *greater than* the threshold (reference eval: ``score > true_thres``).

Average precision is the step-wise area under the precision-recall curve over every
distinct score (the definition of scikit-learn's ``average_precision_score``):
``AP = sum_k (R_k - R_{k-1}) P_k`` with thresholds at the distinct scores in decreasing
order; tied scores form one step.

AP moves with the split's positive rate pi: a random ranking scores AP = pi, and the same
ranking quality reads lower on a split with fewer positives.  Two rate-independent measures
sit beside it:

- **ROC-AUC** (:func:`roc_auc`): the probability that a random positive is scored above a
  random negative, ties counted as half (the Mann-Whitney form)::

      AUC = (1 / (P N)) sum_{i positive} sum_{j negative} ([s_i > s_j] + 1/2 [s_i = s_j])

  It does not depend on pi at all (0.5 for a random ranking, 1 for a perfect one).
- **rate-matched AP** (:func:`rate_matched_average_precision`): the AP the same ranking
  would reach on a split whose positive rate were ``pi_ref`` (e.g. the training split's),
  keeping its true- and false-positive rates at every threshold.  Each negative counts
  ``w`` times::

      w = (pi / (1 - pi)) * ((1 - pi_ref) / pi_ref),    precision_k = TP_k / (TP_k + w FP_k)

  i.e. precision_k = pi_ref TPR_k / (pi_ref TPR_k + (1 - pi_ref) FPR_k); recall and the
  steps are AP's.  At pi_ref = pi, w = 1 and it is AP; a random ranking scores pi_ref.
  Splits of different base rates then read on one scale.

The ``resampled_*`` forms evaluate many bootstrap draws at once: ``counts`` [D, T] says how
often draw d picked trial t (a trial picked k times counts k times; its copies tie, so they
fall into one step), for the paired bootstrap intervals of
``o2o_core.evaluation.bootstrap``.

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


def _check_rate(reference_rate: float) -> float:
    rate = float(reference_rate)
    if not 0.0 < rate < 1.0:
        raise ValueError(f"a reference positive rate must be in (0, 1), not {reference_rate}")
    return rate


def negative_weight(positive_rate, reference_rate: float):
    """``w = (pi / (1 - pi)) * ((1 - pi_ref) / pi_ref)``: the weight of one negative that
    turns a split of positive rate ``pi`` (a float or an array) into one of ``pi_ref``."""
    rate = _check_rate(reference_rate)
    pi = np.asarray(positive_rate, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return (pi / (1.0 - pi)) * ((1.0 - rate) / rate)


class Ranking:
    """The trials of one method in score order, ready to count any bootstrap draw of them.

    ``Ranking(scores, labels).cumulative(counts)`` gives, for draws ``counts`` [D, T], the
    weighted positives ``tp`` and negatives ``fp`` [D, K] scored at or above each of the K
    distinct scores (decreasing order): the precision-recall and ROC curves of every draw,
    from which :func:`ap_from_cumulative` and :func:`auc_from_cumulative` read AP,
    rate-matched AP and ROC-AUC.  Sorting happens once, here.
    """

    def __init__(self, scores, labels):
        scores, labels = _check(scores, labels)
        order = np.argsort(-scores, kind="mergesort")
        sorted_labels = labels[order]
        last_of_each_score = np.r_[np.flatnonzero(np.diff(scores[order])), len(scores) - 1]
        self.size = len(scores)
        self.positive_columns = order[sorted_labels == 1]
        self.negative_columns = order[sorted_labels == 0]
        # how many positive / negative trials rank at or above each distinct score
        self.positives_upto = np.cumsum(sorted_labels)[last_of_each_score] if len(scores) else np.empty(0, int)
        self.negatives_upto = last_of_each_score + 1 - self.positives_upto

    @staticmethod
    def _gather(counts: np.ndarray, columns: np.ndarray, upto: np.ndarray) -> np.ndarray:
        if not len(columns):
            return np.zeros((len(counts), len(upto)))
        running = np.cumsum(counts[:, columns], axis=1)
        return np.where(upto > 0, running[:, np.maximum(upto - 1, 0)], 0).astype(np.float64)

    def cumulative(self, counts) -> tuple[np.ndarray, np.ndarray]:
        """(tp, fp) [D, K] of draws ``counts`` [D, T] (class docstring)."""
        counts = np.asarray(counts)
        if counts.ndim != 2 or counts.shape[1] != self.size:
            raise ValueError(f"counts {counts.shape} do not match {self.size} trials")
        return (self._gather(counts, self.positive_columns, self.positives_upto),
                self._gather(counts, self.negative_columns, self.negatives_upto))


def ap_from_cumulative(tp: np.ndarray, fp: np.ndarray, reference_rate: float | None = None) -> np.ndarray:
    """AP [D] of each row of :meth:`Ranking.cumulative`; with ``reference_rate`` the
    rate-matched AP (each row's negatives weighted by w of its own positive rate).  NaN for
    a row without a positive."""
    positives, negatives = tp[:, -1:], fp[:, -1:]
    if reference_rate is not None:
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(negatives > 0, negative_weight(positives / (positives + negatives), reference_rate), 0.0)
        fp = w * fp
    predicted = tp + fp
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.divide(tp, predicted, out=np.zeros_like(tp), where=predicted > 0)
        recall = tp / positives
    steps = np.diff(recall, axis=1, prepend=0.0)
    ap = np.sum(steps * precision, axis=1)
    ap[positives[:, 0] == 0] = math.nan
    return ap


def auc_from_cumulative(tp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """ROC-AUC [D] of each row of :meth:`Ranking.cumulative` (Mann-Whitney, ties as half):
    sum over distinct scores of (positives there) x (negatives below + half the negatives
    there), over P N.  NaN for a row without a positive or without a negative."""
    positives, negatives = tp[:, -1], fp[:, -1]
    pos_here = np.diff(tp, axis=1, prepend=0.0)           # positives at each distinct score
    neg_here = np.diff(fp, axis=1, prepend=0.0)
    neg_below = fp[:, -1:] - fp                            # negatives scored lower
    with np.errstate(invalid="ignore", divide="ignore"):
        auc = np.sum(pos_here * (neg_below + 0.5 * neg_here), axis=1) / (positives * negatives)
    auc[(positives == 0) | (negatives == 0)] = math.nan
    return auc


def resampled_average_precision(scores, labels, counts, reference_rate: float | None = None) -> np.ndarray:
    """AP of every draw at once (module docstring): ``scores`` [T], ``labels`` [T] in {0, 1},
    ``counts`` [D, T]; returns [D] (NaN for a draw without a positive).

    ``reference_rate`` None: plain AP, equal to :func:`average_precision` of the resampled
    trials (``scores[rows]``, ``labels[rows]``; tested).  A rate in (0, 1): the rate-matched
    AP at that reference rate, each draw's negatives weighted by its own positive rate.
    A score no draw picked adds a zero step.
    """
    if reference_rate is not None:
        _check_rate(reference_rate)
    ranking = Ranking(scores, labels)
    if ranking.size == 0:
        return np.full(len(counts), math.nan)
    return ap_from_cumulative(*ranking.cumulative(counts), reference_rate)


def resampled_roc_auc(scores, labels, counts) -> np.ndarray:
    """ROC-AUC of every draw at once (module docstring; ties as half): ``scores`` [T],
    ``labels`` [T], ``counts`` [D, T]; returns [D], NaN for a draw without a positive or
    without a negative."""
    ranking = Ranking(scores, labels)
    if ranking.size == 0:
        return np.full(len(counts), math.nan)
    return auc_from_cumulative(*ranking.cumulative(counts))


def roc_auc(scores, labels) -> float:
    """ROC-AUC of ``scores`` [T] against 0/1 ``labels`` [T] (ties as half); NaN when either
    class is absent."""
    scores, labels = _check(scores, labels)
    return float(resampled_roc_auc(scores, labels, np.ones((1, len(scores))))[0])


def rate_matched_average_precision(scores, labels, reference_rate: float) -> float:
    """The AP of ``scores`` [T] against 0/1 ``labels`` [T] at the reference positive rate
    ``reference_rate`` (module docstring); NaN without a positive, 1 for a perfect ranking
    (and for a split without negatives, where no weight can add a false positive)."""
    scores, labels = _check(scores, labels)
    _check_rate(reference_rate)
    return float(resampled_average_precision(scores, labels, np.ones((1, len(scores))), reference_rate)[0])


def ranking_metrics(scores, labels, reference_rate: float | None) -> dict:
    """The rate-independent metrics the reports carry beside :func:`binary_metrics`.

    Returns:
        dict(auc, rate_matched_ap, positive_rate, reference_rate) as floats (NaN where
        undefined; ``rate_matched_ap`` NaN when ``reference_rate`` is None).
    """
    scores, labels = _check(scores, labels)
    count = len(labels)
    return {"auc": roc_auc(scores, labels),
            "rate_matched_ap": (math.nan if reference_rate is None
                                else rate_matched_average_precision(scores, labels, reference_rate)),
            "positive_rate": float(labels.sum() / count) if count else math.nan,
            "reference_rate": math.nan if reference_rate is None else float(reference_rate)}


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion k / n (n >= 1): the interval of a
    success rate over n independent outcomes (label audits, closed-loop success rates)."""
    if n < 1:
        raise ValueError("the Wilson interval needs n >= 1")
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)
