"""docs/results/summary.json: every number in it comes from a record, and the committed
summary agrees with the committed records."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from helpers.results_fixtures import EVAL_SPLITS, make_run

from experiments.records_io import Records, copy_records
from experiments.summary import build_summary, main, summary_json
from o2o_core.evaluation.bootstrap import bootstrap_ap_difference
from o2o_core.evaluation.metrics import (
    average_precision,
    f_score,
    rate_matched_average_precision,
    resampled_average_precision,
    roc_auc,
)

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "experiments" / "records"
DRAWS, SEED = 200, 3
#: Rounding of each kind of number in the summary (half of its last digit, plus float slack).
TOLERANCE = {"margin_points": 6e-4, "interval_points": 6e-4, "train_cpu_hours": 6e-5}


def _versus(per: dict, other: str, split: str) -> dict:
    """Ours against ``other`` from the fabricated per-trial scores, paired by trial id."""
    ours, theirs = per["ours"][split], per[other][split]
    by_trial = dict(zip(theirs["trial"], theirs["score"]))
    a, labels = np.asarray(ours["score"]), np.asarray(ours["label"])
    b = np.asarray([by_trial[t] for t in ours["trial"]])
    ap_a, ap_b = average_precision(a, labels), average_precision(b, labels)
    return {"method": other, "ours_ap": ap_a, "other_ap": ap_b, "margin_points": 100 * (ap_a - ap_b),
            "interval_points": list(bootstrap_ap_difference(a, b, labels, DRAWS, SEED))}


def _point(metric: str, scores, labels, rate: float) -> float:
    if metric == "ap":
        return average_precision(scores, labels)
    if metric == "auc":
        return roc_auc(scores, labels)
    return rate_matched_average_precision(scores, labels, rate)


def _bootstrap(per: dict, split: str, rate: float) -> dict:
    """{method: {metric: [DRAWS]}}: each method's metric on every bootstrap draw, the draws
    written out (``rng.integers(0, T, T)`` of ``default_rng(SEED)`` over ours' trial order)."""
    ours = per["ours"][split]
    labels = np.asarray(ours["label"])
    aligned = {m: np.asarray([dict(zip(t[split]["trial"], t[split]["score"]))[i] for i in ours["trial"]])
               for m, t in per.items()}
    rng = np.random.default_rng(SEED)
    rows = [rng.integers(0, len(labels), len(labels)) for _ in range(DRAWS)]
    return {m: {k: np.asarray([_point(k, a[r], labels[r], rate) for r in rows]) for k in ("ap", "auc",
                                                                                          "rate_matched_ap")}
            for m, a in aligned.items()}


def _values(per: dict, method: str, split: str, rate: float) -> dict:
    p = per[method][split]
    return {k: _point(k, p["score"], p["label"], rate) for k in ("auc", "rate_matched_ap")}


def _versus_by(metric: str, per: dict, other: str, split: str, rate: float, draws: dict) -> dict:
    """Ours' ``metric`` (auc, rate_matched_ap) against ``other``'s, the interval from the
    written-out draws."""
    a, b = _values(per, "ours", split, rate)[metric], _values(per, other, split, rate)[metric]
    interval = np.percentile(100 * (draws["ours"][metric] - draws[other][metric]), [2.5, 97.5])
    return {"method": other, f"ours_{metric}": a, f"other_{metric}": b, "margin_points": 100 * (a - b),
            "interval_points": list(interval)}


def _by_category(report: dict, per: dict, split: str, rate: float):
    """Every method's AP per category of ``split``, from the fabricated report (None without
    categories)."""
    block = report["splits"][split].get("categories")
    if block is None:
        return None
    out = {}
    for role in ("scene", "object"):
        category_of = dict(zip(block["trial"], block[role]))
        out[role] = {}
        for category in set(block[role]):
            rows = {}
            for method, trials in per.items():
                p = trials[split]
                keep = [i for i, t in enumerate(p["trial"]) if category_of[t] == category]
                labels = [p["label"][i] for i in keep]
                scores = [p["score"][i] for i in keep]
                both = 0 < sum(labels) < len(labels)
                rows[method] = (len(keep), int(sum(labels)), {
                    "ap": average_precision(scores, labels) if sum(labels) else None,
                    "auc": roc_auc(scores, labels) if both else None,
                    "rate_matched_ap": rate_matched_average_precision(scores, labels, rate) if sum(labels) else None})
            trials_n, positives, _ = rows["ours"]
            out[role][category] = {"trials": trials_n, "positives": positives,
                                   **{k: {m: v[k] for m, (_, _, v) in rows.items()}
                                      for k in ("ap", "auc", "rate_matched_ap")}}
    return out


def expected_summary(truth: dict) -> dict:
    """The summary as it must be, built from what make_run wrote (not from the records)."""
    tasks = {}
    for task, stop in truth["stops"].items():
        data = {}
        for (root, t, split), counts in truth["manifests"].items():
            if t == task:
                use = "evaluation" if root == "data-eval" else (
                    "training" if split == "train_cat_train_shape" else "validation")
                data.setdefault(use, {})[split] = counts
        report = truth["reports"][task]
        at_stop = [r for r in report["runs"] if r["step"] == stop]
        per = {r["method"]: r["per_trial"] for r in at_stop}
        training = truth["manifests"][("data", task, "train_cat_train_shape")]
        rate = training["positives"] / training["trials"]        # the reference: the training split's
        evaluation = {}
        for split in EVAL_SPLITS:
            methods = {}
            draws = _bootstrap(per, split, rate)
            for method, trials in per.items():
                p = trials[split]
                threads = truth["threads"][(task, method)]
                wall = [r["wall_s"] for r in truth["logs"][(task, method)] if r["step"] == stop][-1]
                methods[method] = {"step": stop, "trials": len(p["label"]), "positives": int(sum(p["label"])),
                                   "ap": average_precision(p["score"], p["label"]),
                                   **_values(per, method, split, rate),
                                   "intervals": {k: list(np.percentile(v, [2.5, 97.5]))
                                                 for k, v in draws[method].items()},
                                   "f_score": f_score(p["score"], p["label"]), "threads": threads,
                                   "train_cpu_hours": wall * threads / 3600}
            best = max((m for m in methods if m != "ours"), key=lambda m: methods[m]["ap"])
            evaluation[split] = {"trials": report["splits"][split]["trials"],
                                 "positives": report["splits"][split]["positives"], "methods": methods,
                                 "ours_vs_best_other": _versus(per, best, split),
                                 "ours_vs_ablated": _versus(per, "ablated", split),
                                 "by_category": _by_category(report, per, split, rate),
                                 "reference_protocol": None}          # stacking's only
            for metric in ("auc", "rate_matched_ap"):
                best = max((m for m in methods if m != "ours"), key=lambda m: methods[m][metric])
                evaluation[split][f"ours_vs_best_other_{metric}"] = _versus_by(metric, per, best, split, rate, draws)
                evaluation[split][f"ours_vs_ablated_{metric}"] = _versus_by(metric, per, "ablated", split, rate, draws)
        tasks[task] = {"table_step": stop, "data": data, "evaluation": evaluation,
                       "excluded_runs": [{"method": r["method"], "step": r["step"]}
                                         for r in report["runs"] if r["step"] != stop],
                       "reference_rate": {"value": rate, "source": (
                           f"training split train_cat_train_shape, its manifest: {training['positives']} of "
                           f"{training['trials']} trials positive")}}
    return {"format": "o2o-afford-results-summary", "format_version": 2,
            "bootstrap": {"draws": DRAWS, "seed": SEED, "level": 0.95}, "tasks": tasks}


def assert_matches(got, want, path="summary", key=None) -> int:
    """Same structure, same keys, every number equal up to its rounding; returns the count
    of numbers compared."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), f"{path}: keys {sorted(got)} != {sorted(want)}"
        return sum(assert_matches(got[k], want[k], f"{path}.{k}", k) for k in want)
    if isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{path}: {got!r} != {want!r}"
        return sum(assert_matches(g, w, f"{path}[{i}]", key) for i, (g, w) in enumerate(zip(got, want)))
    if isinstance(want, bool) or isinstance(want, str) or want is None:
        assert got == want, f"{path}: {got!r} != {want!r}"
        return 0
    if isinstance(want, (int, np.integer)) and not isinstance(want, bool):
        assert type(got) is int and got == want, f"{path}: {got!r} != {want!r}"
        return 1
    assert isinstance(got, float) and abs(got - want) <= TOLERANCE.get(key, 6e-7), f"{path}: {got!r} != {want!r}"
    return 1


@pytest.fixture
def run(tmp_path):
    truth = make_run(tmp_path / "run")
    copy_records(tmp_path / "run" / "data", tmp_path / "run" / "data-eval", tmp_path / "run" / "runs",
                 tmp_path / "records")
    return tmp_path, truth


def test_every_number_of_the_summary_comes_from_the_records(run):
    tmp_path, truth = run
    out = tmp_path / "summary.json"
    assert main(["--records", str(tmp_path / "records"), "--out", str(out), "--draws", str(DRAWS),
                 "--seed", str(SEED)]) == 0
    summary = json.loads(out.read_text())
    compared = assert_matches(summary, expected_summary(truth))
    assert compared > 500                                  # every number, not a few
    placement = summary["tasks"]["placement"]
    assert placement["table_step"] == 600 and summary["tasks"]["fitting"]["table_step"] == 900
    # the b-3branch run of another step has the best AP of all, yet is not compared
    assert placement["excluded_runs"] == [{"method": "b-3branch", "step": 300}]
    for split in EVAL_SPLITS:
        assert "b-3branch" not in placement["evaluation"][split]["methods"]
        assert placement["evaluation"][split]["ours_vs_best_other"]["method"] == "ablated"
        by_scene = placement["evaluation"][split]["by_category"]["scene"]
        assert set(by_scene) == {"cabinet", "safe", "table"}
        assert by_scene["safe"]["positives"] == 0 and set(by_scene["safe"]["ap"].values()) == {None}
        assert summary["tasks"]["fitting"]["evaluation"][split]["by_category"] is None


def test_the_check_catches_a_number_not_taken_from_a_record(run):
    tmp_path, truth = run
    summary = json.loads(summary_json(build_summary(Records.at(tmp_path / "records"), DRAWS, SEED)))
    want = expected_summary(truth)
    for edit in (lambda s: s["tasks"]["fitting"]["data"]["training"]["train_cat_train_shape"].update(positives=1),
                 lambda s: s["tasks"]["placement"]["evaluation"]["test_cat"]["ours_vs_ablated"].update(
                     interval_points=[0.0, 1.0]),
                 lambda s: s["tasks"]["fitting"]["evaluation"]["test_cat"]["methods"]["ours"].update(extra=0.5),
                 lambda s: s["tasks"]["placement"]["evaluation"]["test_cat"]["by_category"]["scene"]["table"][
                     "ap"].update(ours=0.5),
                 # a rate-independent number or column gone or wrong
                 lambda s: s["tasks"]["fitting"]["evaluation"]["test_cat"]["methods"]["b-bbox"].pop("auc"),
                 lambda s: s["tasks"]["placement"]["evaluation"]["train_cat_test_shape"]["methods"]["ours"][
                     "intervals"].pop("rate_matched_ap"),
                 lambda s: s["tasks"]["fitting"]["evaluation"]["train_cat_test_shape"].pop("ours_vs_ablated_auc"),
                 lambda s: s["tasks"]["placement"]["evaluation"]["test_cat"]["ours_vs_best_other_rate_matched_ap"]
                 .update(interval_points=[-9.0, 9.0]),
                 lambda s: s["tasks"]["placement"]["evaluation"]["test_cat"]["by_category"]["object"]["mug"][
                     "auc"].update(ablated=0.5),
                 lambda s: s["tasks"]["fitting"]["reference_rate"].update(value=0.5)):
        bad = copy.deepcopy(summary)
        edit(bad)
        with pytest.raises(AssertionError):
            assert_matches(bad, want)


def test_summary_is_deterministic(run):
    tmp_path, _ = run
    outs = [tmp_path / "a.json", tmp_path / "b.json"]
    for out in outs:
        main(["--records", str(tmp_path / "records"), "--out", str(out), "--draws", "50"])
    assert outs[0].read_bytes() == outs[1].read_bytes()
    assert json.loads(outs[0].read_text())["bootstrap"] == {"draws": 50, "seed": 0, "level": 0.95}


def test_summary_reads_a_gzipped_report_like_a_plain_one(run):
    tmp_path, _ = run
    plain = summary_json(build_summary(Records.at(tmp_path / "records"), 20, 0))
    copy_records(tmp_path / "run" / "data", tmp_path / "run" / "data-eval", tmp_path / "run" / "runs",
                 tmp_path / "records", gzip_above=1000)
    assert sorted(p.name for p in (tmp_path / "records" / "eval").iterdir()) == ["fitting.json.gz",
                                                                               "placement.json.gz"]
    assert summary_json(build_summary(Records.at(tmp_path / "records"), 20, 0)) == plain


def test_committed_summary_agrees_with_committed_records():
    records = Records.at(COMMITTED)
    summary_path = REPO / "docs" / "results" / "summary.json"
    assert summary_path.is_file(), "records are committed but docs/results/summary.json is not"
    assert summary_path.read_text() == summary_json(build_summary(records)), \
        "docs/results/summary.json is not what the committed records give (experiments/pipeline.sh summary)"
    for task in json.loads(summary_path.read_text())["tasks"]:
        if records.log(task, "ours"):
            assert (REPO / "docs" / "results" / f"{task}-learning-curves.png").is_file()


def test_resampled_average_precision_equals_the_ap_of_the_resampled_trials():
    rng = np.random.default_rng(5)
    labels = (rng.random(300) < 0.2).astype(int)
    scores = np.round(labels * 0.3 + rng.random(300), 1)          # one decimal: many tied scores
    rows = [rng.integers(0, 300, 300) for _ in range(20)] + [np.zeros(300, dtype=int)]   # last: no positive
    labels[0] = 0
    counts = np.stack([np.bincount(r, minlength=300) for r in rows])
    got = resampled_average_precision(scores, labels, counts)
    want = [average_precision(scores[r], labels[r]) for r in rows]
    assert np.allclose(got[:-1], want[:-1], rtol=0, atol=1e-12) and np.isnan(got[-1]) and np.isnan(want[-1])
