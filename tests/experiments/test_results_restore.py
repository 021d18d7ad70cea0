"""Picking a results run up again from its records after data/ and runs/ are lost
(experiments/restore.py, ``experiments/pipeline.sh restore``), and the records
keeping a regenerated split's first record."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.results_fixtures import make_run

from experiments.records_io import copy_records
from experiments.restore import check_splits, main, restore_run_files
from o2o_core.data.manifest import data_differences, read_manifest, write_manifest
from o2o_core.evaluation.report import read_report

REPO = Path(__file__).resolve().parents[2]


def _recorded_then_lost(tmp_path: Path) -> tuple[Path, Path, dict]:
    """A fabricated run, its records, and the run's directories removed; returns (run, records, truth)."""
    truth = make_run(tmp_path / "run")
    run, records = tmp_path / "run", tmp_path / "records"
    copy_records(run / "data", run / "data-eval", run / "runs", records, gzip_above=10_000)
    assert (records / "eval" / "fitting.json.gz").is_file()     # the gzip'd form is restored too
    shutil.rmtree(run)
    return run, records, truth


def _regenerate(records: Path, run: Path, task: str, split_root: str, split: str, **change) -> Path:
    """Write the recorded manifest of a split under ``run`` again, with other timings (and ``change``)."""
    manifest = read_manifest(records / split_root / task / split)
    manifest.update(runs=[{"wall_s": 999.0, "trials": manifest["trials"], "source": {"commit": "later"}}],
                    seconds={"total": 1.0}, **change)
    write_manifest(run / split_root / task / split, manifest)
    return run / split_root / task / split


def test_the_report_and_ours_log_come_back_and_nothing_is_overwritten(tmp_path):
    run, records, truth = _recorded_then_lost(tmp_path)
    written = restore_run_files(records, run / "runs", "fitting")
    assert written == [run / "runs" / "eval" / "fitting.json", run / "runs" / "fitting-ours" / "log.csv"]
    assert read_report(written[0]) == truth["reports"]["fitting"]
    assert written[1].read_bytes() == (records / "runs" / "fitting-ours" / "log.csv").read_bytes()
    assert not (run / "runs" / "fitting-b-bbox").exists()      # only ours' log: the others train again
    written[1].write_text("step\n")                            # a newer log is kept
    assert restore_run_files(records, run / "runs", "fitting") == []
    assert written[1].read_text() == "step\n"


def test_each_regenerated_split_is_compared_with_its_record(tmp_path):
    run, records, _ = _recorded_then_lost(tmp_path)
    _regenerate(records, run, "fitting", "data", "train_cat_train_shape")
    _regenerate(records, run, "fitting", "data", "train_cat_test_shape", trials=100, complete=False)
    recorded = read_manifest(records / "data-eval" / "fitting" / "test_cat")
    _regenerate(records, run, "fitting", "data-eval", "test_cat", positives=recorded["positives"] - 1)
    verdicts = {(use, split): (verdict, ok) for use, split, verdict, ok in
                check_splits(records, run / "data", run / "data-eval", "fitting")}
    assert verdicts == {
        ("training", "train_cat_train_shape"): ("same trials as the record", True),
        ("validation", "train_cat_test_shape"): ("unfinished: 100 of 300 trials", True),
        ("evaluation", "train_cat_test_shape"): ("not generated", True),
        ("evaluation", "test_cat"): ("differs from the record in positives", False)}


def test_a_part_is_a_part_only_with_the_records_shards_seeds_and_config():
    from o2o_core.data.manifest import part_of

    record = {"trials": 300, "config": {"seed": 0}, "shards": ["a.h5", "b.h5"],
              "seeds": {"seed": 0, "shards": {"a.h5": 1, "b.h5": 2}}}
    part = {"trials": 100, "config": {"seed": 0}, "shards": ["a.h5"], "seeds": {"seed": 0, "shards": {"a.h5": 1}}}
    assert part_of(record, part)
    assert not part_of(record, {**part, "trials": 300})                          # not fewer trials
    assert not part_of(record, {**part, "config": {"seed": 1}})
    assert not part_of(record, {**part, "shards": ["c.h5"], "seeds": {"shards": {"c.h5": 1}}})
    assert not part_of(record, {**part, "seeds": {"seed": 0, "shards": {"a.h5": 7}}})


def test_a_finished_split_with_more_trials_than_its_record_differs(tmp_path):
    run, records, _ = _recorded_then_lost(tmp_path)
    recorded = read_manifest(records / "data" / "placement" / "train_cat_train_shape")
    _regenerate(records, run, "placement", "data", "train_cat_train_shape", trials=recorded["trials"] + 100)
    (verdict, ok), = [(v, ok) for use, split, v, ok in check_splits(records, run / "data", run / "data-eval",
                                                                   "placement") if use == "training"]
    assert not ok and verdict == "differs from the record in trials"


def test_records_keep_the_first_record_of_a_regenerated_split(tmp_path):
    run, records, _ = _recorded_then_lost(tmp_path)
    record = records / "data" / "fitting" / "train_cat_train_shape" / "manifest.json"
    before = record.read_bytes()
    _regenerate(records, run, "fitting", "data", "train_cat_train_shape")
    assert data_differences(json.loads(before), read_manifest(run / "data" / "fitting" / "train_cat_train_shape")) == []
    assert copy_records(run / "data", run / "data-eval", run / "runs", records, ["fitting"]) == []
    assert record.read_bytes() == before                       # the timings of the run that made the results
    # while the split is being made again (fewer trials, its shards among the record's): kept
    _regenerate(records, run, "fitting", "data", "train_cat_train_shape", trials=10, complete=False)
    assert copy_records(run / "data", run / "data-eval", run / "runs", records, ["fitting"]) == []
    _regenerate(records, run, "fitting", "data", "train_cat_train_shape", positives=1)
    assert copy_records(run / "data", run / "data-eval", run / "runs", records, ["fitting"]) == [record]
    assert json.loads(record.read_text())["positives"] == 1


def test_the_command_exits_1_when_a_split_differs(tmp_path, capsys):
    run, records, _ = _recorded_then_lost(tmp_path)
    args = ["--records", str(records), "--runs", str(run / "runs"), "--data", str(run / "data"),
            "--eval-data", str(run / "data-eval"), "--check-data", "fitting"]
    _regenerate(records, run, "fitting", "data", "train_cat_train_shape")
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "restored" in out and "train_cat_train_shape: same trials as the record" in out
    _regenerate(records, run, "fitting", "data-eval", "test_cat", scenes=1)
    assert main(args) == 1
    assert "differs from the record in scenes" in capsys.readouterr().out


def test_the_pipeline_stage_restores_and_checks(tmp_path):
    run, records, _ = _recorded_then_lost(tmp_path)
    _regenerate(records, run, "fitting", "data", "train_cat_train_shape")
    env = {**os.environ, "DATA": str(run / "data"), "EVAL_DATA": str(run / "data-eval"), "RUNS": str(run / "runs"),
           "RECORDS": str(records), "PY": sys.executable}
    done = subprocess.run(["bash", str(REPO / "experiments" / "pipeline.sh"), "restore", "fitting"], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (run / "runs" / "eval" / "fitting.json").is_file() and "same trials as the record" in done.stdout
    _regenerate(records, run, "fitting", "data", "train_cat_train_shape", positives=0)
    again = subprocess.run(["bash", str(REPO / "experiments" / "pipeline.sh"), "restore", "fitting"], env=env,
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 1 and "differs from the record in positives" in again.stdout


def test_the_eval_stage_keeps_a_method_whose_checkpoint_is_gone(tmp_path):
    """The user's path after a loss: `eval` scores the runs it finds and carries the report's
    other methods at the table step over; with no checkpoint left it changes nothing."""
    from helpers.tiny_runs import tiny, write_splits

    from o2o_core import cli

    data, runs = tmp_path / "data", tmp_path / "runs"
    write_splits(data, "placement", scans=3, trials_per_scan=8, n=256, m=48)
    for method, seed in (("ours", 1), ("b-bbox", 2)):
        assert cli.main(["train", "--task", "placement", "--method", method, "--data", str(data), "--out",
                         str(runs / f"placement-{method}"), "--steps", "2", "--seed", str(seed),
                         "--checkpoint-every", "2", "--val-every", "2", *tiny()]) == 0
    env = {**os.environ, "RUNS": str(runs), "DATA": str(data), "EVAL_DATA": str(data), "PY": sys.executable,
           "O2O": f"{sys.executable} -m o2o_core.cli", "METHODS_OTHER": "b-bbox", "METHODS_CUT": ""}

    def pipeline_eval():
        done = subprocess.run(["bash", str(REPO / "experiments" / "pipeline.sh"), "eval", "placement"],
                              capture_output=True, text=True, env=env, timeout=600)
        assert done.returncode == 0, done.stderr
        return done, json.loads((runs / "eval" / "placement.json").read_text())

    _, first = pipeline_eval()
    assert [r["method"] for r in first["runs"]] == ["ours", "b-bbox"]
    shutil.rmtree(runs / "placement-b-bbox" / "checkpoints")
    done, second = pipeline_eval()
    ours, bbox = second["runs"]
    assert "carried over" in done.stderr and bbox["carried_over"] is True and "carried_over" not in ours
    assert bbox["per_trial"] == first["runs"][1]["per_trial"]
    assert json.dumps(bbox["metrics"]) == json.dumps(first["runs"][1]["metrics"])
    shutil.rmtree(runs / "placement-ours" / "checkpoints")
    before = (runs / "eval" / "placement.json").read_bytes()
    done, _ = pipeline_eval()
    assert "nothing to evaluate" in done.stderr and (runs / "eval" / "placement.json").read_bytes() == before


def _retrained(records: Path, run: Path, task: str, method: str, rows: int | None = None, **change) -> Path:
    """The recorded log.csv of a run written under ``run`` again, with other timings, its first
    ``rows`` rows, and ``change`` = {column: (step, value)}."""
    import csv

    with open(records / "runs" / f"{task}-{method}" / "log.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    table = table[:rows]
    for row in table:
        row["wall_s"], row["samples_per_s"] = "1.5", "99"
        for column, (step, value) in change.items():
            if int(row["step"]) == step:
                row[column] = value
    path = run / "runs" / f"{task}-{method}" / "log.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    return path


def test_runs_trained_again_are_compared_with_their_records_but_for_timings(tmp_path, capsys):
    run, records, _ = _recorded_then_lost(tmp_path)
    restore_run_files(records, run / "runs", "fitting")           # ours' log comes back as it was
    _retrained(records, run, "fitting", "b-bbox")
    _retrained(records, run, "fitting", "b-3branch", rows=6)
    _retrained(records, run, "fitting", "ablated", loss=(150, "0.123"))
    from experiments.restore import check_runs

    verdicts = {m: (v, ok) for m, v, ok in check_runs(records, run / "runs", "fitting")}
    assert verdicts == {"ours": ("same as the record to step 950", True),
                        "b-bbox": ("same as the record to step 900", True),
                        "b-3branch": ("unfinished: same as the record to step 300 of 900", True),
                        "ablated": ("differs from the record at step 150 in loss", False)}
    args = ["--records", str(records), "--runs", str(run / "runs"), "--check-runs", "fitting"]
    assert main(args) == 1
    assert "differs from the record at step 150 in loss" in capsys.readouterr().out
    _retrained(records, run, "fitting", "ablated")
    assert main(args) == 0


def test_the_methods_to_train_again_are_those_the_report_lacks_at_the_table_step(tmp_path, capsys):
    from experiments.restore import methods_to_train

    run, records, truth = _recorded_then_lost(tmp_path)
    others = ["b-posnor", "b-bbox", "b-3branch", "ablated"]
    with pytest.raises(ValueError, match="table step is unknown"):      # no ours log yet
        methods_to_train(run / "runs", "placement", others)
    restore_run_files(records, run / "runs", "placement")
    restore_run_files(records, run / "runs", "fitting")
    # placement's report holds b-3branch at another step only; fitting's holds all five at 900
    assert methods_to_train(run / "runs", "placement", others) == ["b-3branch"]
    assert methods_to_train(run / "runs", "fitting", others) == []
    report = run / "runs" / "eval" / "fitting.json"
    kept = json.loads(report.read_text())
    kept["runs"] = [r for r in kept["runs"] if r["method"] not in ("b-bbox", "ablated")]
    report.write_text(json.dumps(kept))
    assert methods_to_train(run / "runs", "fitting", others) == ["b-bbox", "ablated"]
    assert main(["--runs", str(run / "runs"), "--to-train", "b-posnor b-bbox", "fitting"]) == 0
    assert capsys.readouterr().out == "b-bbox\n"
    report.unlink()                                              # no report: everything trains
    assert methods_to_train(run / "runs", "fitting", others) == others


def test_a_record_written_before_complete_existed_reads_as_finished():
    """Older manifests have no ``complete``: they were written once, finished.  A finished
    regeneration of such a split is the same; one still being made is not."""
    old = {"task": "stacking", "trials": 100, "positives": 10, "shards": ["a"]}
    assert data_differences(old, {**old, "complete": True}) == []
    assert data_differences(old, {**old, "complete": False}) == ["complete"]
