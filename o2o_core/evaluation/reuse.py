"""Reusing an earlier evaluation of the same weights on the same trials (``o2o eval --reuse``).

Scoring a run on both held-out splits is the long part of ``o2o eval`` (tens of minutes
per run on two CPU cores at the results run's split sizes).  A comparison table needs
every method in one report, so without reuse each method added to a task's report would
score the methods already in it again.  With ``--reuse REPORT``, a run entry of REPORT
stands in for scoring a run when all of this holds:

- its ``weights_sha256`` equals the sha256 of the run's weights (the checkpoint's verified
  sidecar), so it is the same model, whatever its path;
- the report's ``seed`` and ``batch_size`` equal this evaluation's (they decide the point
  subsampling and the scoring chunks);
- for every split evaluated now, the earlier report evaluated the same split directory
  (``path``, ``trials_in_split``) on the same trials (ids) with the same labels and
  categories, and the entry holds that split's metrics and per-trial scores.

Anything else is scored again.  Entries written before reports recorded ``weights_sha256``
and ``batch_size`` never match.  A reused entry says where it came from (``reused_from``).

``--carry-over STEP`` (:func:`carried_over`) keeps, besides, the entries of the reports'
methods that are not among the runs evaluated now and were trained STEP steps, under the
same conditions except the weights: their checkpoints need not exist any more.  That is how a task's report is completed after
its run directories were lost and the splits regenerated with the same commands: the trials
and labels are checked identical, so the scores of the earlier evaluation still hold.
"""

from __future__ import annotations

from o2o_core.evaluation.report import load_reports

#: A split's fields that must be identical for its scores to carry over.
SPLIT_KEYS = ("path", "trials", "positives", "trials_in_split", "categories")


def load_reusable(paths) -> list[tuple[str, dict]]:
    """(path, report) of each ``--reuse`` report, in the order given."""
    return list(zip((str(p) for p in paths), load_reports(paths)))


def _same_split(then: dict | None, now: dict) -> bool:
    return then is not None and all(then.get(key) == now[key] for key in SPLIT_KEYS)


def _same_setting(report: dict, task: str, seed: int, batch_size: int, splits: dict) -> bool:
    """``report`` evaluated ``task`` with this seed and batch size on these splits."""
    return (report.get("task") == task and report.get("seed") == seed and report.get("batch_size") == batch_size
            and all(_same_split(report.get("splits", {}).get(s), info) for s, info in splits.items()))


def _scores_cover(entry: dict, splits: dict, labels: dict) -> bool:
    """``entry`` holds metrics and per-trial scores of exactly these trials, with these labels."""
    scored = entry.get("per_trial", {})
    return all(s in entry.get("metrics", {}) and s in scored
               and len(scored[s].get("trial", ())) == len(labels[s])
               and dict(zip(scored[s]["trial"], scored[s].get("label", ()))) == labels[s] for s in splits)


def find_reusable(reports: list[tuple[str, dict]], task: str, sha256: str, seed: int, batch_size: int,
                  splits: dict, labels: dict) -> tuple[str, dict] | None:
    """The first earlier (report path, run entry) that stands for scoring these weights now.

    Args:
        reports: :func:`load_reusable` output.
        sha256: the weights' sha256.
        splits: this evaluation's ``report["splits"]`` (split -> path, trials, positives,
            trials_in_split, categories).
        labels: split -> {trial id: label} of the trials evaluated now.
    """
    for path, report in reports:
        if not _same_setting(report, task, seed, batch_size, splits):
            continue
        for entry in report["runs"]:
            if entry.get("weights_sha256") == sha256 and _scores_cover(entry, splits, labels):
                return path, entry
    return None


def split_scores(entry: dict, splits) -> dict:
    """``{"metrics": ..., "per_trial": ...}`` of a run entry, for ``splits`` only."""
    return {"metrics": {s: entry["metrics"][s] for s in splits},
            "per_trial": {s: entry["per_trial"][s] for s in splits}}


def carried_over(reports: list[tuple[str, dict]], task: str, seed: int, batch_size: int, splits: dict,
                 labels: dict, methods_now, step: int) -> list[tuple[str, dict]]:
    """(report path, run entry) of each method of the earlier reports that is not in
    ``methods_now`` and whose entry is at training ``step``, where the report scored these
    trials in this setting (the first report and entry of a method win).  Arguments as
    :func:`find_reusable`; the weights are not checked: they may be gone.
    """
    found: dict[str, tuple[str, dict]] = {}
    for path, report in reports:
        if not _same_setting(report, task, seed, batch_size, splits):
            continue
        for entry in report["runs"]:
            method = entry.get("method")
            if (method not in methods_now and method not in found and entry.get("step") == step
                    and _scores_cover(entry, splits, labels)):
                found[method] = (path, entry)
    return list(found.values())
