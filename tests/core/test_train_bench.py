"""`o2o bench-train`: grouped vs one-query training steps in one run (keys, equality, bad input).

Timing is never asserted (benchmarks are not tests); this checks the command's contract on a
small run.
"""


import pytest
import torch

from o2o_core import cli
from o2o_core.benchmarks.grouped_training import RESULT_KEYS, run_bench_train


def test_bench_train_reports_every_key_and_equal_logits():
    before = torch.get_num_threads()
    try:
        result = run_bench_train("small", "ours", groups=2, queries=2, threads=1, repeats=1, trials_per_scan=4,
                                 progress=False)
    finally:
        torch.set_num_threads(before)
    assert set(RESULT_KEYS) <= set(result)
    assert result["samples_per_s"] > 0 and result["reference_samples_per_s"] > 0
    assert result["speedup"] == pytest.approx(result["reference_step_ms"] / result["step_ms"])
    assert result["max_abs_logit_diff"] <= 1e-4
    assert result["groups"] == 2 and result["queries"] == 2 and result["batch_size"] == 4
    assert 1 <= result["distinct_objects_per_batch"] <= 4
    assert result["dtype"] in ("fp32", "bf16") and result["device"] == "cpu" and result["cpu"]


def test_bench_train_cli_rejects_bad_input(capsys):
    assert cli.main(["bench-train", "--groups", "3"]) == 2
    assert "--groups must be even" in capsys.readouterr().err
    assert cli.main(["bench-train", "--queries", "0"]) == 2
    with pytest.raises(SystemExit):
        cli.main(["bench-train", "--method", "nope"])


def test_passive_omp_wait_is_set_only_before_torch_loads_and_never_over_the_user(monkeypatch):
    import sys

    from o2o_core.training.omp import prefer_passive_wait

    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    assert prefer_passive_wait() == "unchanged (torch already loaded)"      # this process imported torch
    monkeypatch.delitem(sys.modules, "torch")
    assert prefer_passive_wait() == "PASSIVE"
    import os
    assert os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    assert prefer_passive_wait() == "ACTIVE"
