"""The paired bootstrap of evaluation metrics over a split's trials (seeded, reproducible).

    from o2o_core.evaluation.bootstrap import resample, percentile_interval, bootstrap_difference
    draws = resample({"ours": scores_a, "b-bbox": scores_b}, labels)   # {name: {metric: [D]}}
    lo, hi = percentile_interval(draws["ours"]["ap"])

Every metric and every method resampled with the same seed on the same trials sees the same
draws, so differences between methods are paired.  ``o2o eval``'s intervals
(o2o_core/evaluation/rate_metrics.py) and the results run's summary (experiments/summary.py)
both draw here.  Metrics as fractions; differences in points (x100).
"""

from __future__ import annotations

import math

import numpy as np

from o2o_core.evaluation.metrics import Ranking, ap_from_cumulative, auc_from_cumulative

DRAWS = 1000
SEED = 0


#: The metrics a bootstrap resamples, as the report's ``metrics`` keys: AP, the rate-matched
#: AP at the task's reference rate and ROC-AUC (o2o_core.evaluation.metrics).
RESAMPLED_METRICS: tuple[str, ...] = ("ap", "rate_matched_ap", "auc")


def bootstrap_counts(count: int, draws: int = DRAWS, seed: int = SEED):
    """The bootstrap draws over ``count`` trials, in chunks: yields ``counts`` [chunk, T]
    (how often each draw picked each trial; at most ~2e6 numbers per chunk).

    Draw d picks ``rng.integers(0, T, T)`` of ``numpy.random.default_rng(seed)``, so every
    metric and every method resampled with the same seed on the same trials sees the same
    draws (the pairing of the paired intervals).
    """
    rng = np.random.default_rng(seed)
    chunk = max(1, 2_000_000 // max(1, count))          # draws per batch: [chunk, T] float64 arrays
    for start in range(0, draws, chunk):
        yield np.stack([np.bincount(rng.integers(0, count, count), minlength=count)
                        for _ in range(min(chunk, draws - start))])


def _from_cumulative(metric: str, tp: np.ndarray, fp: np.ndarray, reference_rate: float | None) -> np.ndarray:
    if metric == "ap":
        return ap_from_cumulative(tp, fp)
    if metric == "rate_matched_ap":
        return np.full(len(tp), math.nan) if reference_rate is None else ap_from_cumulative(tp, fp, reference_rate)
    if metric == "auc":
        return auc_from_cumulative(tp, fp)
    raise ValueError(f"no resampled form of metric {metric!r} (known: {', '.join(RESAMPLED_METRICS)})")


def resample(scores: dict, labels: np.ndarray, metrics=RESAMPLED_METRICS, reference_rate: float | None = None,
             draws: int = DRAWS, seed: int = SEED) -> dict:
    """Every metric of every entry of ``scores`` on the same bootstrap draws
    (:func:`bootstrap_counts`; ``o2o_core.evaluation.metrics.Ranking`` counts each draw once for all
    metrics).

    Args:
        scores: {name: scores [T]} of methods that scored the same trials, in one order.
        labels: [T] in {0, 1}.
        metrics: names of RESAMPLED_METRICS.
        reference_rate: the rate-matched AP's reference rate (None: that metric is NaN).
    Returns:
        {name: {metric: [draws] values}} (NaN for a draw where the metric is undefined).
    """
    labels = np.asarray(labels)
    if not len(labels):
        return {name: {metric: np.full(draws, math.nan) for metric in metrics} for name in scores}
    rankings = {name: Ranking(values, labels) for name, values in scores.items()}
    out = {name: {metric: [] for metric in metrics} for name in scores}
    for counts in bootstrap_counts(len(labels), draws, seed):
        for name, ranking in rankings.items():
            tp, fp = ranking.cumulative(counts)
            for metric in metrics:
                out[name][metric].append(_from_cumulative(metric, tp, fp, reference_rate))
    return {name: {metric: np.concatenate(parts) for metric, parts in by_metric.items()}
            for name, by_metric in out.items()}


def percentile_interval(values: np.ndarray) -> tuple[float, float]:
    """The 95 % percentile interval of bootstrap ``values`` [D] (NaN draws left out; NaN, NaN
    when every draw is NaN)."""
    values = np.asarray(values, dtype=np.float64)
    if not np.isfinite(values).any():
        return math.nan, math.nan
    lo, hi = np.nanpercentile(values, [2.5, 97.5])
    return float(lo), float(hi)


def bootstrap_difference(a: np.ndarray, b: np.ndarray, labels: np.ndarray, metric: str = "ap",
                         reference_rate: float | None = None, draws: int = DRAWS,
                         seed: int = SEED) -> tuple[float, float]:
    """95 % interval of metric(a) - metric(b) in points (x100), resampling trials with
    replacement (paired: both methods see the same draw; :func:`bootstrap_counts`).

    ``a``, ``b``: scores [T] of two methods on the same trials; ``labels`` [T] in {0, 1};
    ``metric``: one of RESAMPLED_METRICS.
    """
    both = resample({"a": a, "b": b}, labels, (metric,), reference_rate, draws, seed)
    return percentile_interval((both["a"][metric] - both["b"][metric]) * 100)


def bootstrap_ap_difference(a: np.ndarray, b: np.ndarray, labels: np.ndarray, draws: int = DRAWS,
                            seed: int = SEED) -> tuple[float, float]:
    """95 % interval of AP(a) - AP(b) in points (:func:`bootstrap_difference` of AP)."""
    return bootstrap_difference(a, b, labels, "ap", None, draws, seed)


def paired_scores(run_a: dict, run_b: dict, split: str):
    """(scores a [T], scores b [T], labels [T]) on the trials of ``split`` that both report
    runs scored (matched by trial index), or None when either lacks per-trial scores."""
    ta, tb = (run.get("per_trial", {}).get(split) for run in (run_a, run_b))
    if not ta or not tb:
        return None
    b_by_trial = dict(zip(tb["trial"], tb["score"]))
    keep = [i for i, t in enumerate(ta["trial"]) if t in b_by_trial]
    a = np.asarray([ta["score"][i] for i in keep], dtype=np.float64)
    b = np.asarray([b_by_trial[ta["trial"][i]] for i in keep], dtype=np.float64)
    return a, b, np.asarray([ta["label"][i] for i in keep])
