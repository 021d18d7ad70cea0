"""o2o_core.evaluation.bf16_check: fp32 vs bf16 AP of the heatmap on labelled trials."""

import json

import numpy as np

from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.random_model import randomised_model
from o2o_core.evaluation.bf16_check import check_split, main
from o2o_core.models.checkpoint import save_checkpoint
from o2o_core.training.synthetic import write_synthetic_split


def test_bf16_check_on_a_synthetic_split(tmp_path, capsys):
    for split in ("train_cat_test_shape", "test_cat"):
        write_synthetic_split(tmp_path / "data", "placement", split, scans=2, trials_per_scan=6,
                              n=TINY.n_scene, m=TINY.n_object, seed=1)
    weights, _ = save_checkpoint(tmp_path / "w", randomised_model("ours", TINY, "placement", seed=0))
    r = check_split("placement", tmp_path / "data", "test_cat", str(weights), max_trials=8)
    assert r["trials"] == 8 and 0 <= r["positives"] <= 8
    for key in ("ap_fp32", "ap_bf16"):
        assert np.isnan(r[key]) or 0 <= r[key] <= 100
    assert r["max_abs_score_diff"] < 0.2
    assert main(["--data", str(tmp_path / "data"), "--tasks", "placement", "--weights", str(weights),
                 "--max-trials", "4", "--out", str(tmp_path / "out.json")]) == 0
    out = json.loads((tmp_path / "out.json").read_text())
    assert len(out["splits"]) == 2 and "max_abs_ap_change_points" in out
    assert capsys.readouterr().out.count("\n") == 3
