"""``experiments/pipeline.sh ship TASK``: the weights shipped now are copied and scored on the
same evaluation splits as ours, and ours replaces them only where it has the higher AP on both."""

import json
import os
import subprocess
import sys
from pathlib import Path

from helpers.tiny_runs import tiny, write_splits

from experiments.ship import ship
from o2o_core import cli

ROOT = Path(__file__).resolve().parents[2]


def _pipeline(stage: str, runs: Path, eval_data: Path, weights: Path) -> subprocess.CompletedProcess:
    """``experiments/pipeline.sh STAGE placement`` on these directories, with this python."""
    env = {**os.environ, "RUNS": str(runs), "EVAL_DATA": str(eval_data), "WEIGHTS_DIR": str(weights),
           "PY": sys.executable, "O2O": f"{sys.executable} -m o2o_core.cli"}
    return subprocess.run(["bash", str(ROOT / "experiments" / "pipeline.sh"), stage, "placement"],
                          capture_output=True, text=True, env=env, timeout=600)


def test_ship_scores_the_shipped_weights_once_and_ships_only_a_better_run(tmp_path):
    data, runs, weights = tmp_path / "data", tmp_path / "runs", tmp_path / "weights"
    write_splits(data, "placement", scans=3, trials_per_scan=8, n=256, m=48)
    for name, seed in (("old", 1), ("placement-ours", 2)):
        assert cli.main(["train", "--task", "placement", "--method", "ours", "--data", str(data), "--out",
                         str(runs / name), "--steps", "2", "--seed", str(seed), "--checkpoint-every", "2",
                         "--val-every", "2", *tiny()]) == 0
    ship(runs / "old", weights)
    old_sha = json.loads((weights / "placement.json").read_text())["weights_sha256"]
    run = runs / "placement-ours" / "checkpoints" / "step-0000002.safetensors"
    (runs / "eval").mkdir()
    assert cli.main(["eval", "--task", "placement", "--data", str(data), "--runs", str(run),
                     "--out", str(runs / "eval" / "placement.json"), "--no-progress", "--threads", "2"]) == 0

    def pipeline_ship():
        return _pipeline("ship", runs, data, weights)

    done = pipeline_ship()
    scored = runs / "eval" / "shipped" / f"placement-{old_sha[:12]}.json"
    old_entry = json.loads(scored.read_text())["runs"][0]
    assert old_entry["weights_sha256"] == old_sha                   # the copy holds the shipped bytes
    new_entry = json.loads((runs / "eval" / "placement.json").read_text())["runs"][0]
    better = all(new_entry["metrics"][s]["ap"] > old_entry["metrics"][s]["ap"] for s in new_entry["metrics"])
    shipped_sha = json.loads((weights / "placement.json").read_text())["weights_sha256"]
    if better:
        assert done.returncode == 0 and shipped_sha != old_sha, done.stderr
    else:
        assert done.returncode != 0 and "not shipped" in done.stderr and shipped_sha == old_sha
    # a second ship scores nothing again: better, the shipped weights are now ours' own tensors
    # (shipped again, no comparison); not better, their score is kept by their sha256
    mtime = scored.stat().st_mtime_ns
    again = pipeline_ship()
    assert scored.stat().st_mtime_ns == mtime
    assert (again.returncode == 0) == better, again.stderr
    if not better:
        assert json.loads((weights / "placement.json").read_text())["weights_sha256"] == old_sha


def test_score_shipped_scores_the_shipped_weights_without_a_run_and_the_records_keep_it(tmp_path):
    """After runs/ was lost there is no run of ours to ship, but the weights shipped now can still
    be scored on the regenerated evaluation splits; the records keep that report by sha256."""
    from experiments.records_io import Records, copy_records

    data, runs, weights, records = (tmp_path / n for n in ("data", "runs", "weights", "records"))
    write_splits(data, "placement", scans=3, trials_per_scan=8, n=256, m=48)

    def score_shipped():
        return _pipeline("score-shipped", runs, data, weights)

    missing = score_shipped()
    assert missing.returncode != 0 and "no weights shipped" in missing.stderr
    assert cli.main(["train", "--task", "placement", "--method", "ours", "--data", str(data), "--out",
                     str(runs / "old"), "--steps", "2", "--checkpoint-every", "2", "--val-every", "2", *tiny()]) == 0
    ship(runs / "old", weights)
    sha = json.loads((weights / "placement.json").read_text())["weights_sha256"]
    done = score_shipped()
    assert done.returncode == 0, done.stderr
    scored = runs / "eval" / "shipped" / f"placement-{sha[:12]}.json"
    entry = json.loads(scored.read_text())["runs"][0]
    assert entry["weights_sha256"] == sha and set(entry["metrics"]) >= {"train_cat_test_shape"}
    mtime = scored.stat().st_mtime_ns
    assert score_shipped().returncode == 0 and scored.stat().st_mtime_ns == mtime    # scored once per sha256

    copy_records(data, data, runs, records, ["placement"])
    kept = Records.at(records).shipped_report("placement", sha)
    assert kept is not None and kept["runs"][0]["metrics"] == entry["metrics"]
    assert Records.at(records).shipped_report("placement", "0" * 64) is None
