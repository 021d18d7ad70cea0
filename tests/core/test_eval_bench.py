"""`o2o bench-eval`: grouped vs one-trial scoring in one run (keys, equal logits, bad input).

Timing is never asserted (benchmarks are not tests); this checks the command's contract on a
small run.
"""

import json

import pytest
import torch

from o2o_core import cli
from o2o_core.benchmarks.grouped_scoring import RESULT_KEYS, run_bench_eval


def test_bench_eval_reports_every_key_and_equal_logits():
    before = torch.get_num_threads()
    try:
        result = run_bench_eval("small", "b-posnor", scans=3, trials_per_scan=5, batch_size=8, threads=1,
                                repeats=1, progress=False)
    finally:
        torch.set_num_threads(before)
    assert set(RESULT_KEYS) <= set(result)
    assert result["trials"] == 15 and result["trials_per_s"] > 0 and result["reference_trials_per_s"] > 0
    assert result["speedup"] == pytest.approx(result["reference_seconds"] / result["seconds"])
    assert result["max_abs_logit_diff"] <= 1e-4
    assert result["device"] == "cpu" and result["cpu"]


def test_bench_eval_cli_prints_json_last_and_rejects_bad_input(capsys):
    before = torch.get_num_threads()
    try:
        assert cli.main(["bench-eval", "--scans", "2", "--trials-per-scan", "2", "--repeats", "1", "--threads", "1",
                         "--no-progress"]) == 0
    finally:
        torch.set_num_threads(before)
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["trials"] == 4
    assert cli.main(["bench-eval", "--scans", "0"]) == 2
    assert "scans must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["bench-eval", "--method", "nope"])


def test_bench_eval_on_a_real_split_with_trained_weights(tmp_path):
    from o2o_core.models import build_model
    from o2o_core.models.checkpoint import save_checkpoint
    from o2o_core.training.synthetic import write_synthetic_split

    split = write_synthetic_split(tmp_path, "placement", "test_cat", scans=4, trials_per_scan=6, n=1024, m=256)
    torch.manual_seed(2)
    weights, _ = save_checkpoint(tmp_path / "ckpt", build_model("b-bbox", "small", "placement"), {})
    before = torch.get_num_threads()
    try:
        result = run_bench_eval(scans=3, threads=1, repeats=1, progress=False, data=str(split), weights=str(weights))
    finally:
        torch.set_num_threads(before)
    assert result["method"] == "b-bbox" and result["weights"] == str(weights) and result["data"] == str(split)
    assert result["scans"] == 3 and result["trials"] == 18 and result["trials_per_scan"] == 6
    assert result["max_abs_logit_diff"] <= 1e-4
    with pytest.raises(ValueError, match="go together"):
        run_bench_eval(data=str(split))
