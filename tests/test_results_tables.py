"""o2o_core.evaluation.results_tables renders RESULTS.md's tables from manifests and logs."""

import json

import numpy as np

from o2o_core.evaluation.results_tables import (bootstrap_ap_difference, curves_table, data_table,
                                                training_table, verdict_table, ablation_margin_table)


def test_tables_read_manifests_and_logs(tmp_path):
    split = tmp_path / "data" / "fitting" / "train_cat_train_shape"
    split.mkdir(parents=True)
    split.joinpath("manifest.json").write_text(json.dumps(
        {"trials": 200, "positives": 30, "scenes": 10, "runs": [{"wall_s": 40.0}, {"wall_s": 2.4}]}))
    run = tmp_path / "runs" / "fitting-ours"
    run.mkdir(parents=True)
    run.joinpath("log.csv").write_text(
        "step,wall_s,lr,loss,accuracy,samples_per_s,val_loss,val_accuracy,val_ap,val_f_score\n"
        "20,10.0,0.001,0.6,0.7,30.0,0.5,0.8,0.61,0.5\n"
        "40,21.0,0.001,0.5,0.8,34.0,0.4,0.8,0.72,0.6\n")
    data = data_table(tmp_path / "data", None)
    assert "| fitting | train_cat_train_shape | training | 200 | 30 | 15.0 % | 10 | 42 |" in data
    assert "| fitting | ours | 21 | 40 | 32.0 |" in training_table(tmp_path / "runs", 40)
    assert "| fitting | ours | 61.0 | 72.0 |" in curves_table(tmp_path / "runs", 20, 40)


def test_verdict_table_compares_ours_with_the_best_other_method(tmp_path):
    def run(method, ap_shape, ap_cat):
        return {"method": method, "metrics": {"train_cat_test_shape": {"ap": ap_shape}, "test_cat": {"ap": ap_cat}}}
    report = tmp_path / "fitting.json"
    report.write_text(json.dumps({"task": "fitting", "runs": [run("ours", 0.8, 0.5), run("b-bbox", 0.7, 0.6),
                                                                 run("ablated", 0.75, 0.55)]}))
    table = verdict_table([report])
    assert "| fitting | train_cat_test_shape | 80.0 | ablated | 75.0 | +5.0 |  | yes |" in table
    assert "| fitting | test_cat | 50.0 | b-bbox | 60.0 | -10.0 |  | no |" in table
    assert "| fitting | test_cat | 50.0 | 55.0 | -5.0 |  |" in ablation_margin_table([report])


def test_bootstrap_interval_brackets_the_observed_difference():
    rng = np.random.default_rng(0)
    labels = (rng.random(400) < 0.3).astype(int)
    good = labels + rng.normal(0, 0.5, 400)          # informative scores
    bad = rng.normal(0, 1, 400)                      # uninformative
    lo, hi = bootstrap_ap_difference(good, bad, labels, draws=300)
    assert 0 < lo < hi                                # good beats bad, clearly
    lo, hi = bootstrap_ap_difference(good, good, labels, draws=50)
    assert lo == hi == 0
