"""run_status: where a results run stands, read from its split manifests and log.csv files."""

import subprocess
import sys
from pathlib import Path

from results_fixtures import make_run

from o2o_core.evaluation.records import Records
from o2o_core.evaluation.run_status import main, run_status, split_status
from o2o_core.training.convergence import ConvergenceRule

ROOT = Path(__file__).resolve().parents[1]


def _records(root):
    return Records(root / "data", root / "data-eval", root / "runs", root / "runs" / "eval")


def test_splits_and_runs_are_read_back_as_written(tmp_path):
    truth = make_run(tmp_path)
    records = _records(tmp_path)
    splits = {(s["use"], s["split"]): s for s in split_status(records, "placement", 460, 300)}
    for (root, task, split), counts in truth["manifests"].items():
        if task != "placement":
            continue
        use = "evaluation" if root == "data-eval" else ("training" if split == "train_cat_train_shape"
                                                        else "validation")
        assert (splits[(use, split)]["trials"], splits[(use, split)]["positives"]) == (
            counts["trials"], counts["positives"])
    assert splits[("training", "train_cat_train_shape")]["target_positives"] == 460
    assert splits[("validation", "train_cat_test_shape")]["target_positives"] is None
    runs = {r["method"]: r for r in run_status(records, "placement", ConvergenceRule(min_steps=5000))}
    ours = [r for r in truth["logs"][("placement", "ours")] if "val_ap" in r]
    assert runs["ours"]["step"] == ours[-1]["step"] == 600            # not the row logged after it
    assert runs["ours"]["val_ap"] == ours[-1]["val_ap"]
    assert runs["ours"]["verdict"] == 5000                            # below min_steps: train on


def test_a_task_not_started_is_listed_as_such_and_the_pipeline_stage_prints_it(tmp_path):
    make_run(tmp_path)
    records = _records(tmp_path)
    assert all(s["trials"] is None for s in split_status(records, "pushing", 20000, 1000))
    assert all(r["step"] is None for r in run_status(records, "pushing", ConvergenceRule()))
    env = {"DATA": str(tmp_path / "data"), "EVAL_DATA": str(tmp_path / "data-eval"),
           "RUNS": str(tmp_path / "runs"), "PY": sys.executable, "PATH": "/usr/bin:/bin"}
    out = subprocess.run(["bash", str(ROOT / "tools" / "results_pipeline.sh"), "status", "placement", "pushing"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "2000 trials" in out.stdout and "of 20000 positives" in out.stdout      # the script's target
    assert "pushing\n  validation train_cat_test_shape  not started" in out.stdout


def test_an_unknown_task_is_a_clear_error(capsys):
    assert main(["--data", "x", "shelving"]) == 2
    assert "unknown task" in capsys.readouterr().err
