"""Training-time validation: the whole validation split by default, and its bootstrap AP
error ``val_ap_se`` in log.csv (old logs without the column still read)."""

import argparse

import numpy as np
import pytest

from o2o_core import cli
from o2o_core.commands import train as train_command
from o2o_core.evaluation.metrics import average_precision, bootstrap_ap_se, roc_auc
from o2o_core.training import trainer
from o2o_core.training.convergence import validation_series
from o2o_core.training.logger import COLUMNS, TrainLogger, read_log
from o2o_core.training.synthetic import write_synthetic_split


def test_validation_indices_are_all_trials_unless_a_subset_is_asked_for():
    assert np.array_equal(trainer.validation_indices(None, 37, 0), np.arange(37))
    subset = trainer.validation_indices(16, 37, 0)
    assert len(subset) == 16 and len(set(subset)) == 16 and np.all(np.diff(subset) > 0)
    assert np.array_equal(subset, trainer.validation_indices(16, 37, 0))          # fixed, seeded
    assert np.array_equal(trainer.validation_indices(50, 37, 0), np.arange(37))
    assert trainer.validation_indices(0, 37, 0) is None and trainer.validation_indices(None, 0, 0) is None


def test_o2o_train_validates_on_the_whole_split_by_default():
    parser = argparse.ArgumentParser(prog="o2o")
    train_command.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train", "--task", "fitting", "--data", "d", "--out", "o"])
    assert train_command.build_config(args).val_size is None
    args = parser.parse_args(["train", "--task", "fitting", "--data", "d", "--out", "o", "--val-size", "0"])
    assert train_command.build_config(args).val_size == 0


def test_a_run_scores_every_validation_trial_and_logs_the_bootstrap_error(tmp_path, monkeypatch):
    data = tmp_path / "data"
    write_synthetic_split(data, "placement", "train_cat_train_shape", scans=4, trials_per_scan=8, n=256, m=48,
                          seed=0)
    # 530 trials: more than the 512 the default once subsampled to
    write_synthetic_split(data, "placement", "train_cat_test_shape", scans=53, trials_per_scan=10, n=128, m=48,
                          seed=1)
    calls = []
    real = trainer.score_trials

    def recording(model, dataset, indices=None, **kwargs):
        result = real(model, dataset, indices, **kwargs)
        calls.append((len(dataset), None if indices is None else list(indices), result))
        return result

    monkeypatch.setattr(trainer, "score_trials", recording)
    run = tmp_path / "run"
    assert cli.main(["train", "--task", "placement", "--data", str(data), "--out", str(run), "--steps", "2",
                     "--batch-size", "8", "--scene-points", "128", "--object-points", "32", "--threads", "1",
                     "--checkpoint-every", "0", "--val-every", "2", "--log-every", "2", "--no-progress",
                     "--no-tensorboard"]) == 0
    assert len(calls) == 1
    for count, indices, _ in calls:
        assert count == 530 and indices == list(range(530))                   # all of them, no subsample
    rows = [r for r in read_log(run / "log.csv") if r["val_ap"] is not None]
    assert [r["step"] for r in rows] == [2]
    scores, labels = calls[-1][2]["scores"], calls[-1][2]["labels"]
    assert rows[-1]["val_ap"] == pytest.approx(average_precision(scores, labels), rel=1e-5)
    se = bootstrap_ap_se(scores, labels, draws=trainer.VAL_BOOTSTRAP_DRAWS, seed=0)
    assert se > 0 and rows[-1]["val_ap_se"] == pytest.approx(se, rel=1e-5)
    assert rows[-1]["val_auc"] == pytest.approx(roc_auc(scores, labels), rel=1e-5)
    steps, aps, ses = validation_series(run / "log.csv")
    assert list(steps) == [2] and ses[-1] == pytest.approx(se, rel=1e-5)


def test_a_log_written_before_the_column_still_reads_and_resumes(tmp_path):
    old = [c for c in COLUMNS if c not in ("val_ap_se", "val_auc")]
    assert len(old) == len(COLUMNS) - 2
    path = tmp_path / "log.csv"
    path.write_text(",".join(old) + "\n" + "\n".join(
        ",".join({"step": str(s), "val_ap": "0.5" if s % 2 == 0 else ""}.get(c, "1") for c in old)
        for s in (1, 2, 3, 4)) + "\n")
    rows = read_log(path)
    assert [r["step"] for r in rows] == [1, 2, 3, 4] and rows[1].get("val_ap_se") is None
    steps, aps, ses = validation_series(path)
    assert list(steps) == [2, 4] and list(aps) == [0.5, 0.5] and np.isnan(ses).all()
    logger = TrainLogger(tmp_path, start_step=2, tensorboard=False)     # a resume at step 2
    logger.log(4, val_ap=0.6, val_ap_se=0.02)
    logger.close()
    rows = read_log(path)
    assert [r["step"] for r in rows] == [1, 2, 4]
    assert rows[1]["val_ap_se"] is None and rows[2]["val_ap_se"] == pytest.approx(0.02)
    assert rows[1]["val_auc"] is None
