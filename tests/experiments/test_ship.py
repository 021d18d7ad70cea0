"""experiments.ship: a run becomes the shipped weights only where it beats them, and a
refused or over-budget ship leaves the shipped files as they were."""

import json

import pytest

from experiments import ship as ship_module
from experiments.ship import ShipRefused, copy_shipped, main, ship, shipped_to_beat
from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.random_model import randomised_model
from o2o_core.models.checkpoint import load_checkpoint, save_checkpoint
from o2o_core.platform.provenance import portable_path

SPLITS = {"train_cat_test_shape": (900, 300), "test_cat": (800, 100)}


def checkpoint(tmp_path, name, seed):
    weights, meta = save_checkpoint(tmp_path / name / "step-0000100",
                                    randomised_model("ours", TINY, "placement", seed=seed))
    return weights, json.loads(meta.read_text())["weights_sha256"]


def report(path, *entries):
    """An o2o eval report: entries are (checkpoint, sha256, {split: ap}, optional {split: (trials, pos)})."""
    runs = []
    for ckpt, sha, aps, *sizes in entries:
        sizes = sizes[0] if sizes else SPLITS
        runs.append({"checkpoint": str(ckpt), "method": "ours", "weights_sha256": sha,
                     "metrics": {s: {"ap": ap, "f_score": ap, "count": sizes[s][0], "positives": sizes[s][1]}
                                 for s, ap in aps.items()}})
    path.write_text(json.dumps({"task": "placement", "runs": runs}))
    return path


@pytest.fixture
def shipped(tmp_path):
    """dest holding placement weights (seed 0), and a report that scored a copy of them."""
    old, _ = checkpoint(tmp_path, "old", seed=0)
    dest = tmp_path / "weights"
    ship(old, dest)                                   # nothing shipped yet: no comparison needed
    copy = copy_shipped("placement", dest, tmp_path / "shipped-before")
    sha = json.loads((dest / "placement.json").read_text())["weights_sha256"]
    old_entry = (copy, sha, {"train_cat_test_shape": 0.80, "test_cat": 0.60})
    return dest, report(tmp_path / "old.json", old_entry), old_entry


def state(dest):
    return {f.name: f.read_bytes() for f in dest.iterdir()}


def test_a_run_better_on_every_split_is_shipped_with_its_metrics(tmp_path, shipped):
    dest, old_report, _ = shipped
    new, sha = checkpoint(tmp_path, "new", seed=1)
    rep = report(tmp_path / "new.json", (new, sha, {"train_cat_test_shape": 0.85, "test_cat": 0.61}))
    path = ship(new, dest, rep, [old_report])
    meta = json.loads((dest / "placement.json").read_text())
    assert path == dest / "placement.safetensors" and meta["weights_file"] == "placement.safetensors"
    assert meta["extra"]["evaluation"]["test_cat"]["ap"] == 0.61
    model, _ = load_checkpoint(str(path))                  # the JSON's sha256 checks the new file
    assert model.config["task"] == "placement"
    assert sorted(f.name for f in dest.iterdir()) == ["placement.json", "placement.safetensors"]


@pytest.mark.parametrize("aps, why", [
    ({"train_cat_test_shape": 0.85, "test_cat": 0.59}, "test_cat: the new run's AP 59.0 is not above"),
    ({"train_cat_test_shape": 0.80, "test_cat": 0.70}, "not above the shipped weights' 80.0"),  # a tie is no gain
])
def test_a_run_not_better_on_one_split_is_refused_and_nothing_changes(tmp_path, shipped, aps, why):
    dest, old_report, _ = shipped
    before = state(dest)
    new, sha = checkpoint(tmp_path, "new", seed=1)
    rep = report(tmp_path / "new.json", (new, sha, aps))
    with pytest.raises(ShipRefused, match=why):
        ship(new, dest, rep, [old_report])
    assert state(dest) == before
    ship(new, dest, rep, [old_report], force=True)         # --force ships anyway
    assert state(dest) != before


def test_scores_on_other_trials_or_no_score_of_the_shipped_weights_are_refused(tmp_path, shipped):
    dest, old_report, old_entry = shipped
    new, sha = checkpoint(tmp_path, "new", seed=1)
    better = {"train_cat_test_shape": 0.9, "test_cat": 0.9}
    other_trials = dict(SPLITS, test_cat=(700, 100))
    with pytest.raises(ShipRefused, match="same trials"):
        ship(new, dest, report(tmp_path / "a.json", (new, sha, better, other_trials)), [old_report])
    with pytest.raises(ShipRefused, match="same splits"):
        ship(new, dest, report(tmp_path / "b.json", (new, sha, {"test_cat": 0.9})), [old_report])
    with pytest.raises(ShipRefused, match="no report scores"):
        ship(new, dest, report(tmp_path / "c.json", (new, sha, better)))
    with pytest.raises(ShipRefused, match="pass --report"):
        ship(new, dest)
    # the shipped weights' score may also stand in the run's own report
    ship(new, dest, report(tmp_path / "d.json", (new, sha, better), old_entry))


def test_reshipping_the_run_that_is_shipped_needs_no_comparison(tmp_path, shipped, capsys):
    dest, _, _ = shipped
    old = tmp_path / "old" / "step-0000100.safetensors"
    assert shipped_to_beat(old, dest) is None
    ship(old, dest)                                        # the same tensors, saved again
    sha = json.loads((dest / "placement.json").read_text())["weights_sha256"]
    new, _ = checkpoint(tmp_path, "new", seed=1)
    assert shipped_to_beat(new, dest) == sha
    assert shipped_to_beat(new, tmp_path / "empty") is None
    assert main(["--run", str(new), "--dest", str(dest), "--print-shipped-to-beat"]) == 0
    assert capsys.readouterr().out.strip() == sha


def test_a_ship_over_the_budget_replaces_nothing(tmp_path, shipped, monkeypatch):
    dest, old_report, _ = shipped
    before = state(dest)
    new, sha = checkpoint(tmp_path, "new", seed=1)
    rep = report(tmp_path / "new.json", (new, sha, {"train_cat_test_shape": 0.9, "test_cat": 0.9}))
    monkeypatch.setattr(ship_module, "WEIGHTS_BUDGET_BYTES", sum(len(b) for b in before.values()) - 1)
    with pytest.raises(ShipRefused, match="over the"):
        ship(new, dest, rep, [old_report])
    assert state(dest) == before                           # no staging directory left behind either


def test_the_command_says_why_it_refused(tmp_path, shipped, capsys):
    dest, old_report, _ = shipped
    new, sha = checkpoint(tmp_path, "new", seed=1)
    rep = report(tmp_path / "new.json", (new, sha, {"train_cat_test_shape": 0.5, "test_cat": 0.9}))
    with pytest.raises(SystemExit) as exit_info:
        main(["--run", str(new), "--dest", str(dest), "--report", str(rep), "--shipped-report", str(old_report)])
    assert exit_info.value.code == 1
    assert "not shipped: train_cat_test_shape: the new run's AP 50.0" in capsys.readouterr().err
    assert main(["--run", str(new), "--dest", str(dest), "--report", str(rep), "--force"]) == 0


def test_the_runs_entry_is_found_by_its_weights_even_where_the_report_names_another_path(tmp_path, shipped):
    dest, old_report, _ = shipped
    new, sha = checkpoint(tmp_path, "new", seed=1)
    rep = report(tmp_path / "new.json", ("/elsewhere/step-0000100.safetensors", sha,
                                         {"train_cat_test_shape": 0.9, "test_cat": 0.9}))
    ship(new, dest, rep, [old_report])
    assert json.loads((dest / "placement.json").read_text())["extra"]["evaluation"]["test_cat"]["ap"] == 0.9
    other, _ = checkpoint(tmp_path, "other", seed=2)
    with pytest.raises(ValueError, match="has no evaluation of"):
        ship(other, dest, rep, [old_report])


def test_the_shipped_json_names_its_run_relative_to_the_checkout(tmp_path, monkeypatch):
    weights, _ = checkpoint(tmp_path, "runs/a", seed=0)
    monkeypatch.chdir(tmp_path)
    ship(weights, tmp_path / "weights")
    meta = json.loads((tmp_path / "weights" / "placement.json").read_text())
    assert meta["extra"]["source_run"] == "runs/a/step-0000100.safetensors"
    outside = tmp_path.parent / "elsewhere"
    assert portable_path(outside) == str(outside)                  # not below: kept as given


def test_shipping_what_is_shipped_again_writes_nothing_unless_the_metrics_changed(tmp_path, shipped, capsys):
    dest, old_report, (copy, _sha, _aps) = shipped
    before = {f.name: f.stat().st_mtime_ns for f in dest.iterdir()}
    assert main(["--run", str(copy), "--dest", str(dest)]) == 0
    assert "nothing written" in capsys.readouterr().out
    assert {f.name: f.stat().st_mtime_ns for f in dest.iterdir()} == before
    # the same weights with a report: their metrics are new to the JSON, so it is rewritten
    assert main(["--run", str(copy), "--dest", str(dest), "--report", str(old_report)]) == 0
    assert capsys.readouterr().out.startswith("shipped ")
    assert json.loads((dest / "placement.json").read_text())["extra"]["evaluation"]["test_cat"]["ap"] == 0.60
    before = {f.name: f.stat().st_mtime_ns for f in dest.iterdir()}
    assert main(["--run", str(copy), "--dest", str(dest), "--report", str(old_report)]) == 0   # same metrics
    assert "nothing written" in capsys.readouterr().out
    assert {f.name: f.stat().st_mtime_ns for f in dest.iterdir()} == before


def _calibration(sha):
    from o2o_core.inference.calibration import Calibration
    return Calibration("temperature", {"a": 0.8, "b": -0.3}, positive_rate=0.3, task="placement",
                       weights_sha256=sha)


def test_the_score_calibration_follows_the_shipped_weights(tmp_path, shipped, capsys):
    """A sidecar of the weights replaced is removed (the Predictor would refuse it); a run's
    own sidecar ships with its weights and names the shipped file, so the Predictor takes it."""
    from o2o_core.inference.calibration import find_calibration, save_calibration, sidecar_path

    dest, old_report, _ = shipped
    old_sha = json.loads((dest / "placement.json").read_text())["weights_sha256"]
    save_calibration(_calibration(old_sha), dest / "placement.calibration.json")
    assert find_calibration(dest / "placement.safetensors", old_sha, "placement") is not None
    new, sha = checkpoint(tmp_path, "new", seed=1)
    rep = report(tmp_path / "new.json", (new, sha, {"train_cat_test_shape": 0.85, "test_cat": 0.61}))
    ship(new, dest, rep, [old_report])
    assert not (dest / "placement.calibration.json").exists()
    assert "removed" in capsys.readouterr().out

    newer, newer_sha = checkpoint(tmp_path, "newer", seed=2)
    save_calibration(_calibration(newer_sha), sidecar_path(newer))
    rep2 = report(tmp_path / "newer.json", (newer, newer_sha, {"train_cat_test_shape": 0.9, "test_cat": 0.7}))
    ship(newer, dest, rep2, [rep], force=True)
    shipped_sha = json.loads((dest / "placement.json").read_text())["weights_sha256"]
    cal = find_calibration(dest / "placement.safetensors", shipped_sha, "placement")
    assert cal is not None and cal.params == {"a": 0.8, "b": -0.3} and cal.weights_sha256 == shipped_sha
    from o2o_core.inference.predictor import Predictor
    assert Predictor.from_checkpoint(dest / "placement.safetensors").calibration is not None
