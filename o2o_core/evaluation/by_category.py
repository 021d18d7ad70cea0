"""Every method's AP on the trials of one scene or acting-object category of a split.

``o2o eval`` records, per evaluation split, the categories of the trials it evaluated::

    report["splits"][split]["categories"] = {
        "trial":  [T] trial indices (as in each run's ``per_trial[split]["trial"]``),
        "scene":  [T] scene (root object) category of each trial,
        "object": [T] acting object category of each trial,
        "stack_offset": [T] stacking only: the band of the query's distance to the stack}

Joined with each run's per-trial scores (by trial index, never by position) this gives,
per category, the trials, the positives and every method's AP, ROC-AUC and rate-matched AP
(``o2o_core.evaluation.metrics``) on exactly those trials.  An AP within a category compares methods on
the same trials; across categories it also moves with each category's positive rate, so
read rows, not columns.  ROC-AUC does not depend on that rate, and the rate-matched AP
puts every category at one reference rate (the training split's), so those two read down
a column too.  Reports written before the categories were recorded give None.

``stack_offset`` (stacking): a stacking trial puts the acting object, box centre over the
query point, at the stack's height; its trial meta ``stack_offset`` is that point's
horizontal distance (m) to where the acting object stood when the scene object was dropped
on it.  Within a few centimetres success turns on the two objects' shapes; far away a trial
succeeds only where the scene object does not need the acting object at all (it came to
rest on the ground beside it: releasing it changes nothing, which the criterion, like the
reference's, counts as a success).  Its bands split stacking's AP into those two questions.
"""

from __future__ import annotations

import numpy as np

from o2o_core.evaluation.metrics import average_precision, rate_matched_average_precision, roc_auc

#: The category roles of every trial, in the order the tables show them.
ROLES = ("scene", "object")
#: Roles recorded only where a task's trials carry them, shown after ROLES.
OPTIONAL_ROLES = ("stack_offset",)
#: Upper edges (m) of the ``stack_offset`` bands; the last band is open.
STACK_OFFSET_EDGES = (0.02, 0.05, 0.10)


def stack_offset_band(offset_m: float) -> str:
    """The band name of a stacking query ``offset_m`` metres from the stack, e.g. "2-5 cm"
    (names sort in distance order)."""
    low = 0.0
    for edge in STACK_OFFSET_EDGES:
        if offset_m < edge:
            return f"{100 * low:g}-{100 * edge:g} cm"
        low = edge
    return f">= {100 * low:g} cm"


def stack_offset_bands(dataset, indices) -> list[str] | None:
    """[T] band of each trial ``indices`` of a stacking ``dataset`` (its trial meta
    ``stack_offset``); None when a trial's meta has none (data from elsewhere), so the
    evaluation goes on without the bands."""
    bands = []
    for i in indices:
        offset = dataset.trial_meta(int(i)).get("stack_offset")
        if offset is None:
            return None
        bands.append(stack_offset_band(float(offset)))
    return bands


def recorded_roles(block) -> tuple[str, ...]:
    """ROLES, then those of OPTIONAL_ROLES that ``block`` (a split's ``categories``, or a
    summary's ``by_category``; may be None) holds: the roles to table, in order."""
    return ROLES + tuple(role for role in OPTIONAL_ROLES if block and role in block)


def trial_categories(report: dict, split: str, role: str) -> dict[int, str] | None:
    """{trial index: its ``role`` category} of ``split``, None when the report has none."""
    block = report.get("splits", {}).get(split, {}).get("categories")
    if not block or role not in block:
        return None
    return dict(zip(block["trial"], block[role]))


def _per_category(run: dict, split: str, category_of: dict[int, str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{category: (scores [t], labels [t])} of one run's per-trial scores on ``split``."""
    per = run["per_trial"][split]
    grouped: dict[str, tuple[list, list]] = {}
    for trial, label, score in zip(per["trial"], per["label"], per["score"]):
        scores, labels = grouped.setdefault(category_of[trial], ([], []))
        scores.append(score)
        labels.append(label)
    return {c: (np.asarray(s, np.float64), np.asarray(lab, np.int64)) for c, (s, lab) in grouped.items()}


def _or_none(value: float) -> float | None:
    return None if np.isnan(value) else float(value)


def category_metrics(report: dict, runs: dict[str, dict], split: str, role: str,
                     reference_rate: float | None = None) -> dict[str, dict] | None:
    """Per ``role`` category of ``split``: trials, positives and each run's AP, ROC-AUC and
    rate-matched AP.

    Args:
        report: an ``o2o eval`` report (its ``splits`` block names each trial's categories).
        runs: {method: report run} to compare, each with ``per_trial[split]``.
        reference_rate: the positive rate the rate-matched AP is taken at (None: none).
    Returns:
        {category: {"trials": int, "positives": int, "ap": {method: AP fraction, or None
        for a category without positives}, "auc": {method: ROC-AUC, None without positives
        or without negatives}, "rate_matched_ap": {method: fraction, None without positives
        or without ``reference_rate``}}}, categories sorted by name; None when the report
        records no categories for ``split`` or a run has no per-trial scores.
    """
    category_of = trial_categories(report, split, role)
    if category_of is None or not runs or any(split not in r.get("per_trial", {}) for r in runs.values()):
        return None
    grouped = {method: _per_category(run, split, category_of) for method, run in runs.items()}
    first = grouped[next(iter(grouped))]
    out = {}
    for category in sorted(first):
        labels = first[category][1]
        aps, aucs, matched = {}, {}, {}
        for method, groups in grouped.items():
            scores, method_labels = groups.get(category, (np.empty(0), np.empty(0, np.int64)))
            if len(method_labels) != len(labels) or int(method_labels.sum()) != int(labels.sum()):
                raise ValueError(f"{method} scored other {category} trials of {split} than {next(iter(grouped))}")
            some = len(method_labels) > 0
            aps[method] = _or_none(average_precision(scores, method_labels) if some else np.nan)
            aucs[method] = _or_none(roc_auc(scores, method_labels) if some else np.nan)
            matched[method] = _or_none(rate_matched_average_precision(scores, method_labels, reference_rate)
                                       if some and reference_rate is not None else np.nan)
        out[category] = {"trials": int(len(labels)), "positives": int(labels.sum()), "ap": aps, "auc": aucs,
                         "rate_matched_ap": matched}
    return out


def stack_queries(dataset, indices) -> dict | None:
    """What the protocol needs of a stacking evaluation split, which ``o2o eval`` records as
    ``report["splits"][split]["stacking"]``: ``{"trial": [T] indices, "scan": [T] the trial's
    scene (its (shard, scan row) numbered in dataset order), "offset_m": [T] its trial meta
    ``stack_offset``}`` for trials ``indices`` of ``dataset`` (a TrialDataset); None when a
    trial's meta has no ``stack_offset`` (data from elsewhere)."""
    indices = np.asarray(indices, dtype=np.int64)
    pairs = np.stack([dataset.shard_index, dataset.scan_index], axis=1)
    _, scan = np.unique(pairs, axis=0, return_inverse=True)
    offsets = []
    for i in indices.tolist():
        offset = dataset.trial_meta(i).get("stack_offset")
        if offset is None:
            return None
        offsets.append(float(offset))
    return {"trial": indices.tolist(), "scan": np.asarray(scan).reshape(-1)[indices].tolist(), "offset_m": offsets}
