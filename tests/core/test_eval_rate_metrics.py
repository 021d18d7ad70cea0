"""``o2o eval`` reports ROC-AUC and the rate-matched AP with bootstrap intervals beside AP and
F-score, at a reference rate it records with its source (o2o_core/evaluation/rate_metrics.py)."""

import json
import shutil

import numpy as np
import pytest
from helpers.tiny_runs import tiny, write_splits

from o2o_core import cli
from o2o_core.data.manifest import read_manifest
from o2o_core.evaluation.bootstrap import bootstrap_counts
from o2o_core.evaluation.metrics import average_precision, rate_matched_average_precision, roc_auc
from o2o_core.evaluation.rate_metrics import (
    add_rate_metrics,
    checkpoint_reference,
    resolve_reference_rate,
    split_reference,
)

SPLITS = ("train_cat_test_shape", "test_cat")


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    root = tmp_path_factory.mktemp("rates")
    data = root / "data"
    write_splits(data, "placement", scans=3, trials_per_scan=8, n=256, m=48)
    run = root / "ours"
    assert cli.main(["train", "--task", "placement", "--data", str(data), "--out", str(run), "--steps", "2",
                     *tiny()]) == 0
    report_path, table = root / "report.json", root / "table.md"
    assert cli.main(["eval", "--task", "placement", "--data", str(data), "--runs", str(run), "--out",
                     str(report_path), "--markdown", str(table), "--no-progress", "--threads", "2"]) == 0
    return {"root": root, "data": data, "run": run, "report": json.loads(report_path.read_text()),
            "report_path": report_path, "table": table.read_text()}


def test_the_report_holds_auc_and_rate_matched_ap_with_intervals_at_the_training_rate(evaluated):
    report, data = evaluated["report"], evaluated["data"]
    training = read_manifest(data / "placement" / "train_cat_train_shape")
    rate = training["positives"] / training["trials"]
    assert report["reference_rate"]["value"] == pytest.approx(rate)
    assert report["reference_rate"]["source"].startswith("training split manifest ")
    assert report["bootstrap"] == {"draws": 1000, "seed": 0, "level": 0.95}
    run = report["runs"][0]
    for split in SPLITS:
        m, per = run["metrics"][split], run["per_trial"][split]
        scores, labels = np.asarray(per["score"]), np.asarray(per["label"])
        assert m["auc"] == pytest.approx(roc_auc(scores, labels), abs=1e-12)
        assert m["rate_matched_ap"] == pytest.approx(rate_matched_average_precision(scores, labels, rate), abs=1e-12)
        assert m["positive_rate"] == pytest.approx(labels.mean()) and m["reference_rate"] == pytest.approx(rate)
        assert set(m["intervals"]) == {"ap", "rate_matched_ap", "auc"}
        for key in ("ap", "rate_matched_ap", "auc"):
            lo, hi = m["intervals"][key]
            assert lo <= hi
        # the AP interval is the percentile interval of the AP over the seeded draws
        counts = np.concatenate(list(bootstrap_counts(len(labels), 1000, 0)))
        rows = [np.repeat(np.arange(len(labels)), c) for c in counts]
        aps = [average_precision(scores[r], labels[r]) for r in rows]
        assert m["intervals"]["ap"] == pytest.approx(list(np.nanpercentile(aps, [2.5, 97.5])), abs=1e-9)


def test_the_markdown_shows_the_rate_independent_table_the_rate_and_the_intervals(evaluated):
    table, report = evaluated["table"], evaluated["report"]
    assert "| task | method | F-score (%) | AP (%) |" in table             # the paper's format first
    assert "| task | method | AP at π_ref (%) | ROC-AUC (%) |" in table
    m = {s: report["runs"][0]["metrics"][s] for s in SPLITS}
    cells = [" / ".join(f"{100 * m[s][k]:.1f}" for s in SPLITS) for k in ("rate_matched_ap", "auc")]
    assert f"| placement | Ours | {cells[0]} | {cells[1]} |" in table
    assert f"placement {100 * report['reference_rate']['value']:.1f} % (training split manifest" in table
    lo, hi = m["test_cat"]["intervals"]["auc"]
    assert f"| {100 * m['test_cat']['auc']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] |" in table
    assert ("| task | method | split | positive rate (%) | F-score (%) | AP (%) [95 %] | AP at π_ref (%) [95 %] "
            "| ROC-AUC (%) [95 %] |") in table


def test_the_reference_rate_falls_back_in_order(evaluated, tmp_path):
    report, data = evaluated["report"], evaluated["data"]
    meta = json.loads((evaluated["run"] / "checkpoint.json").read_text())
    assert resolve_reference_rate("placement", report, 0.25, (data,))["source"] == "--reference-rate"
    with pytest.raises(ValueError):
        resolve_reference_rate("placement", report, 1.0)
    # no manifest there: the training data the checkpoint records
    found = resolve_reference_rate("placement", report, None, (tmp_path,), [("ours", meta)])
    recorded = meta["extra"]["data"]
    assert found == checkpoint_reference([("ours", meta)])
    assert found["value"] == pytest.approx(recorded["positives"] / recorded["trials"])
    # nothing about training: the held-out-shape split's own rate, and it says so
    found = resolve_reference_rate("placement", report, None, (tmp_path,), [("ours", {"extra": {}})])
    info = report["splits"]["train_cat_test_shape"]
    assert found == split_reference(report) and found["value"] == pytest.approx(info["positives"] / info["trials"])
    assert "no training split's rate was found" in found["source"]


def test_eval_without_the_training_manifest_uses_the_checkpoints_record(evaluated, tmp_path):
    data = tmp_path / "data"
    for split in SPLITS:
        shutil.copytree(evaluated["data"] / "placement" / split, data / "placement" / split)
    out = tmp_path / "report.json"
    assert cli.main(["eval", "--task", "placement", "--data", str(data), "--runs", str(evaluated["run"]),
                     "--out", str(out), "--no-progress", "--threads", "2"]) == 0
    report = json.loads(out.read_text())
    assert report["reference_rate"]["source"].startswith("the training data recorded in ")
    assert cli.main(["eval", "--task", "placement", "--data", str(data), "--runs", str(evaluated["run"]),
                     "--out", str(out), "--no-progress", "--threads", "2", "--reference-rate", "0.3"]) == 0
    report = json.loads(out.read_text())
    assert report["reference_rate"] == {"value": 0.3, "source": "--reference-rate"}
    per = report["runs"][0]["per_trial"]["test_cat"]
    assert report["runs"][0]["metrics"]["test_cat"]["rate_matched_ap"] == pytest.approx(
        rate_matched_average_precision(per["score"], per["label"], 0.3), abs=1e-12)


def test_a_report_written_before_these_metrics_gets_them_from_its_per_trial_scores(evaluated, tmp_path, capsys):
    old = json.loads(evaluated["report_path"].read_text())
    for key in ("reference_rate", "bootstrap"):
        old.pop(key)
    for split in SPLITS:
        for key in ("auc", "rate_matched_ap", "positive_rate", "reference_rate", "intervals"):
            old["runs"][0]["metrics"][split].pop(key)
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    assert cli.main(["eval", "--from-reports", str(path), "--train-data", str(evaluated["data"])]) == 0
    assert capsys.readouterr().out == evaluated["table"]
    again = add_rate_metrics(json.loads(path.read_text()), evaluated["report"]["reference_rate"])
    for split in SPLITS:          # as JSON text: NaN metrics (precision without a prediction) compare equal
        assert json.dumps(again["runs"][0]["metrics"][split], sort_keys=True) == \
            json.dumps(evaluated["report"]["runs"][0]["metrics"][split], sort_keys=True)
