"""experiments/pipeline.sh records / tables: the run's small files into experiments/records
(nothing large, idempotent) and everything the results page shows rebuilt from them."""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.results_fixtures import make_run

from experiments.records_io import Records, copy_records
from o2o_core.evaluation.report import read_report

REPO = Path(__file__).resolve().parents[2]
PIPELINE = REPO / "experiments" / "pipeline.sh"


def _pipeline(stage: str, run: Path, records: Path, *tasks: str, results: Path | None = None):
    env = {**os.environ, "DATA": str(run / "data"), "EVAL_DATA": str(run / "data-eval"), "RUNS": str(run / "runs"),
           "RECORDS": str(records), "RESULTS_DIR": str(results or records.parent / "results"),
           "PAGE": str((results or records.parent / "results") / "RESULTS.md"),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    return subprocess.run(["bash", str(PIPELINE), stage, *tasks], env=env, capture_output=True, text=True,
                          timeout=600)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_pipeline_script_parses():
    subprocess.run(["bash", "-n", str(PIPELINE)], check=True)


def test_records_stage_copies_the_small_files_only_and_is_idempotent(tmp_path):
    make_run(tmp_path / "run")
    records = tmp_path / "records"
    done = _pipeline("records", tmp_path / "run", records, "placement")
    assert done.returncode == 0, done.stderr
    first = _files(records)
    methods = ("ours", "b-posnor", "b-bbox", "b-3branch", "ablated")
    assert set(first) == ({f"data/placement/{s}/manifest.json" for s in ("train_cat_train_shape", "train_cat_test_shape")}
                          | {f"data-eval/placement/{s}/manifest.json" for s in ("train_cat_test_shape", "test_cat")}
                          | {f"runs/placement-{m}/{f}" for m in methods for f in ("log.csv", "checkpoint.json")}
                          | {"eval/placement.json"})            # placement only; no shard, weight, state, tb
    for name, data in first.items():
        source = tmp_path / "run" / ("runs/" + name if name.startswith("eval/") else name)
        assert source.read_bytes() == data
    again = _pipeline("records", tmp_path / "run", records, "placement")
    assert again.returncode == 0 and "records: 0 file(s) changed" in again.stdout
    assert _files(records) == first
    everything = _pipeline("records", tmp_path / "run", records)
    assert everything.returncode == 0 and "fitting" in everything.stdout
    assert "eval/fitting.json" in _files(records)


def test_a_large_report_is_stored_gzipped_and_read_back_the_same(tmp_path):
    truth = make_run(tmp_path / "run")
    run, records = tmp_path / "run", tmp_path / "records"
    copy_records(run / "data", run / "data-eval", run / "runs", records, ["fitting"], gzip_above=10_000)
    packed = records / "eval" / "fitting.json.gz"
    assert packed.is_file() and not (records / "eval" / "fitting.json").exists()
    assert gzip.decompress(packed.read_bytes()) == (run / "runs" / "eval" / "fitting.json").read_bytes()
    assert Records.at(records).report("fitting") == truth["reports"]["fitting"] == read_report(packed)
    before = packed.read_bytes()
    assert copy_records(run / "data", run / "data-eval", run / "runs", records, ["fitting"], gzip_above=10_000) == []
    assert packed.read_bytes() == before                   # same bytes on a rerun (no time stamp)
    # the report shrinks below the limit (or the limit grows): back to plain, no stale twin
    changed = copy_records(run / "data", run / "data-eval", run / "runs", records, ["fitting"])
    assert set(changed) == {records / "eval" / "fitting.json", packed}
    assert sorted(p.name for p in (records / "eval").iterdir()) == ["fitting.json"]


def test_both_forms_of_one_report_are_refused(tmp_path):
    make_run(tmp_path / "run")
    records = tmp_path / "records"
    copy_records(tmp_path / "run" / "data", tmp_path / "run" / "data-eval", tmp_path / "run" / "runs", records)
    report = records / "eval" / "placement.json"
    (records / "eval" / "placement.json.gz").write_bytes(gzip.compress(report.read_bytes()))
    with pytest.raises(ValueError, match="keep one"):
        Records.at(records).report("placement")


def test_an_updated_record_is_copied_again(tmp_path):
    make_run(tmp_path / "run")
    run, records = tmp_path / "run", tmp_path / "records"
    copy_records(run / "data", run / "data-eval", run / "runs", records)
    log = run / "runs" / "fitting-ours" / "log.csv"
    log.write_text(log.read_text() + "950,999,0.001,0.5,0.8,12,0.4,0.8,0.91,0.7\n")
    assert copy_records(run / "data", run / "data-eval", run / "runs", records) == [
        records / "runs" / "fitting-ours" / "log.csv"]
    assert Records.at(records).table_step("fitting") == 950


def test_tables_stage_builds_tables_summary_and_figures_from_the_records(tmp_path):
    make_run(tmp_path / "run")
    records, results = tmp_path / "records", tmp_path / "results"
    assert _pipeline("records", tmp_path / "run", records).returncode == 0
    # the tables must come from the records, not from the run: take the run's reports away
    for report in (tmp_path / "run" / "runs" / "eval").glob("*.json"):
        report.unlink()
    done = _pipeline("tables", tmp_path / "run", records, results=results)
    assert done.returncode == 0, done.stderr
    summary = json.loads((results / "summary.json").read_text())
    assert sorted(summary["tasks"]) == ["fitting", "placement"]
    assert summary["tasks"]["fitting"]["evaluation"]["test_cat"]["methods"]["ours"]["step"] == 900
    tables = (results / "tables.md").read_text()
    assert "### Does ours have the best AP?" in tables and "| fitting | test_cat | 900 |" in tables
    for task in ("placement", "fitting"):
        assert (results / f"{task}-learning-curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (results / "pushing-learning-curves.png").exists()
    page = (results / "RESULTS.md").read_text()                 # the page, rendered whole, in PAGE
    assert "## Comparison (paper Table 1 format)" in page and "| fitting | test_cat | 900 |" in page
    assert "![placement-learning-curves](placement-learning-curves.png)" in page


def test_records_of_a_real_tiny_train_and_eval_give_the_summary(tmp_path):
    """The real writers (o2o train, o2o eval, the synthetic data writer), not fabricated files."""
    from experiments.summary import build_summary
    from o2o_core import cli
    from o2o_core.training.synthetic import write_synthetic_split

    run = tmp_path / "run"
    for seed, (root, split) in enumerate((("data", "train_cat_train_shape"), ("data", "train_cat_test_shape"),
                                          ("data-eval", "train_cat_test_shape"), ("data-eval", "test_cat"))):
        write_synthetic_split(run / root, "placement", split, scans=4, trials_per_scan=8, n=256, m=48, seed=seed)
    tiny = ["--batch-size", "8", "--scene-points", "128", "--object-points", "32", "--threads", "1",
            "--val-size", "16", "--no-progress", "--no-tensorboard"]
    for method in ("ours", "ablated"):
        assert cli.main(["train", "--task", "placement", "--method", method, "--data", str(run / "data"),
                         "--out", str(run / "runs" / f"placement-{method}"), "--steps", "6", "--checkpoint-every", "3",
                         "--val-every", "3", "--log-every", "3", *tiny]) == 0
    assert cli.main(["eval", "--task", "placement", "--data", str(run / "data-eval"), "--no-progress", "--threads", "1",
                     "--runs", *(str(run / "runs" / f"placement-{m}" / "checkpoints" / "step-0000006.safetensors")
                                 for m in ("ours", "ablated")), "--out", str(run / "runs" / "eval" / "placement.json")]) == 0
    records = tmp_path / "records"
    copy_records(run / "data", run / "data-eval", run / "runs", records)
    assert not [p for p in records.rglob("*") if p.suffix in (".safetensors", ".h5", ".pt")]
    summary = build_summary(Records.at(records), draws=50)["tasks"]["placement"]
    assert summary["table_step"] == 6 and summary["excluded_runs"] == []
    assert summary["data"]["training"]["train_cat_train_shape"]["trials"] == 32
    report = json.loads((run / "runs" / "eval" / "placement.json").read_text())
    for split in ("train_cat_test_shape", "test_cat"):
        result = summary["evaluation"][split]
        assert result["trials"] == report["splits"][split]["trials"] == 32
        for entry in report["runs"]:
            got = result["methods"][entry["method"]]
            assert (got["step"], got["threads"], got["trials"]) == (6, 1, 32)
            assert got["ap"] == pytest.approx(entry["metrics"][split]["ap"], abs=1e-6)
            assert got["train_cpu_hours"] > 0
        assert result["ours_vs_best_other"]["method"] == "ablated"
        assert len(result["ours_vs_ablated"]["interval_points"]) == 2


def test_data_ready_waits_for_every_split_to_reach_its_positives_or_its_cap(tmp_path):
    """placement's sizes at the defaults: validation 500 positives, cap 3600 trials;
    evaluation 1000 positives, cap 6900 trials; training 20000 positives, cap 133500 trials."""
    def manifest(root, split, trials, positives):
        path = tmp_path / root / "placement" / split / "manifest.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"trials": trials, "positives": positives}))

    def ready() -> int:
        env = {**os.environ, "DATA": str(tmp_path / "data"), "EVAL_DATA": str(tmp_path / "data-eval"),
               "PY": sys.executable}
        for name in ("VAL_POSITIVES", "TRAIN_POSITIVES", "EVAL_POSITIVES"):
            env.pop(name, None)
        return subprocess.run(["bash", str(PIPELINE), "data-ready", "placement"], env=env, timeout=60).returncode

    assert ready() != 0                                         # nothing generated yet
    manifest("data", "train_cat_test_shape", 1200, 600)
    manifest("data-eval", "train_cat_test_shape", 2300, 1000)
    manifest("data-eval", "test_cat", 6899, 999)                # neither target nor cap
    manifest("data", "train_cat_train_shape", 44500, 20000)
    assert ready() != 0
    manifest("data-eval", "test_cat", 6900, 999)                # the cap counts as finished
    assert ready() == 0
    manifest("data", "train_cat_train_shape", 44500, 19999)
    assert ready() != 0
    manifest("data", "train_cat_test_shape", 3599, 499)
    manifest("data", "train_cat_train_shape", 44500, 20000)
    assert ready() != 0                                         # the validation split: by its positives
    manifest("data", "train_cat_test_shape", 3600, 499)
    assert ready() == 0                                         # ... or its cap


def test_the_stored_report_names_its_checkpoints_and_splits_relative_to_the_checkout(tmp_path, monkeypatch):
    make_run(tmp_path / "run")
    run, records = tmp_path / "run", tmp_path / "records"
    src = run / "runs" / "eval" / "placement.json"
    report = json.loads(src.read_text())
    report["runs"][0]["checkpoint"] = str(run / "runs" / "placement-ours" / "checkpoints" / "step-0000900.safetensors")
    report["elsewhere"] = "/opt/other/place"              # absolute but not below the checkout: kept
    src.write_text(json.dumps(report))
    monkeypatch.chdir(run)
    copy_records(run / "data", run / "data-eval", run / "runs", records, ["placement"])
    stored = read_report(records / "eval" / "placement.json")
    assert stored["runs"][0]["checkpoint"] == "runs/placement-ours/checkpoints/step-0000900.safetensors"
    assert stored["elsewhere"] == "/opt/other/place"
    assert {k: v for k, v in stored.items() if k not in ("runs", "elsewhere")} == \
        {k: v for k, v in report.items() if k not in ("runs", "elsewhere")}


def test_editing_the_pipeline_while_a_stage_runs_does_not_change_what_it_runs_next(tmp_path):
    """bash reads a script as it goes: a line added while a long stage runs would run after
    it, unless the whole dispatch was read before the stage started."""
    import time

    (tmp_path / "experiments").mkdir()
    script = tmp_path / "experiments" / "pipeline.sh"
    script.write_text(PIPELINE.read_text())
    recipe = subprocess.run([sys.executable, "-m", "experiments.recipe", "shell"], cwd=REPO, capture_output=True,
                            text=True, check=True).stdout
    (tmp_path / "recipe.sh").write_text(recipe)
    slow = tmp_path / "slow-python"                   # the recipe at once, every other call slowly
    slow.write_text(f'#!/bin/sh\nif [ "$2" = experiments.recipe ]; then cat {tmp_path / "recipe.sh"}; exit 0; fi\nsleep 3\n')
    slow.chmod(0o755)
    job = subprocess.Popen(["bash", str(script), "status", "placement"], env={**os.environ, "PY": str(slow)},
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1)
    with open(script, "a") as fh:                     # an edit while `status` runs
        fh.write("echo INJECTED-LINE\n")
    out, err = job.communicate(timeout=60)
    assert job.returncode == 0, err
    assert "INJECTED-LINE" not in out + err
