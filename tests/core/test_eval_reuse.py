"""``o2o eval --reuse``: an earlier report's scores stand in for scoring the same weights on
the same trials, and only then."""

import copy
import json

import pytest
from helpers.tiny_runs import tiny, write_splits

import o2o_core.evaluation.scoring as scoring
from o2o_core import cli
from o2o_core.evaluation.reuse import load_reusable
from o2o_core.evaluation.runs import evaluate_runs

TINY = tiny()


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("reuse")
    data = root / "data"
    write_splits(data, "placement", scans=3, trials_per_scan=8, n=256, m=48)
    runs = {}
    for method, seed in (("ours", 1), ("b-bbox", 2)):
        runs[method] = root / method
        assert cli.main(["train", "--task", "placement", "--method", method, "--data", str(data), "--out",
                         str(runs[method]), "--steps", "2", "--seed", str(seed), *TINY]) == 0
    first = root / "first.json"
    assert cli.main(["eval", "--task", "placement", "--data", str(data), "--runs", str(runs["ours"]),
                     "--out", str(first), "--no-progress", "--threads", "2"]) == 0
    return {"data": data, "runs": runs, "first": first}


def _evaluate(setup, runs, reports, **kw):
    return evaluate_runs("placement", str(setup["data"]), [str(r) for r in runs], progress=False,
                                  reuse=reports, **kw)


def _text(value) -> str:
    """JSON text, so that NaN metrics (precision with no positive prediction) compare equal."""
    return json.dumps(value, sort_keys=True)


def _scored(monkeypatch):
    """Counts the runs that are scored (not reused)."""
    calls, real = [], scoring.score_trials

    def counting(model, *args, **kw):
        calls.append(model.config["method"])
        return real(model, *args, **kw)

    monkeypatch.setattr(scoring, "score_trials", counting)
    return calls


def test_the_same_weights_on_the_same_trials_are_reused_and_a_new_run_is_scored(setup, monkeypatch, tmp_path,
                                                                                  capsys):
    first = json.loads(setup["first"].read_text())
    assert first["runs"][0]["weights_sha256"] and first["batch_size"] == 32
    calls = _scored(monkeypatch)
    both = tmp_path / "both.json"
    assert cli.main(["eval", "--task", "placement", "--data", str(setup["data"]), "--runs",
                     str(setup["runs"]["ours"]), str(setup["runs"]["b-bbox"]), "--out", str(both),
                     "--reuse", str(setup["first"]), "--no-progress", "--threads", "2"]) == 0
    assert "its scores are reused" in capsys.readouterr().err
    assert calls == ["b-bbox", "b-bbox"]                        # two splits, b-bbox only
    report = json.loads(both.read_text())
    ours, bbox = report["runs"]
    assert ours["reused_from"] == str(setup["first"]) and "reused_from" not in bbox
    assert _text(ours["metrics"]) == _text(first["runs"][0]["metrics"])
    assert ours["per_trial"] == first["runs"][0]["per_trial"]
    # b-bbox's entry is what scoring it alone gives
    alone = _evaluate(setup, [setup["runs"]["b-bbox"]], [])
    assert _text(bbox["metrics"]) == _text(alone["runs"][0]["metrics"])


def test_out_may_overwrite_the_reused_report(setup, tmp_path):
    target = tmp_path / "report.json"
    target.write_text(setup["first"].read_text())
    assert cli.main(["eval", "--task", "placement", "--data", str(setup["data"]), "--runs",
                     str(setup["runs"]["ours"]), "--out", str(target), "--reuse", str(target),
                     "--no-progress", "--threads", "2"]) == 0
    again = json.loads(target.read_text())
    assert again["runs"][0]["reused_from"] == str(target) and not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("change", ["weights", "subset", "seed", "batch_size", "labels", "legacy", "task"])
def test_anything_different_is_scored_again(setup, monkeypatch, change):
    first = json.loads(setup["first"].read_text())
    earlier = copy.deepcopy(first)
    runs, kw = [setup["runs"]["ours"]], {}
    if change == "weights":
        runs = [setup["runs"]["b-bbox"]]
    elif change == "subset":
        kw["max_trials"] = 20                                 # other trials than the earlier full split
    elif change == "seed":
        kw["seed"] = 1
    elif change == "batch_size":
        kw["batch_size"] = 16
    elif change == "labels":                                  # same trial ids, one label differs
        labels = earlier["runs"][0]["per_trial"]["test_cat"]["label"]
        labels[0] = 1 - labels[0]
    elif change == "legacy":                                  # written before reports recorded the sha256
        del earlier["runs"][0]["weights_sha256"]
    elif change == "task":
        earlier["task"] = "fitting"
    calls = _scored(monkeypatch)
    report = _evaluate(setup, runs, [("earlier.json", earlier)], **kw)
    assert "reused_from" not in report["runs"][0] and len(calls) == 2
    if change == "labels":                                     # the untouched report is reused
        calls.clear()
        again = _evaluate(setup, runs, [("first.json", first)])
        assert again["runs"][0]["reused_from"] == "first.json" and calls == []


def test_a_missing_reuse_report_is_a_clear_error(setup, tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_reusable([tmp_path / "nope.json"])
    assert cli.main(["eval", "--task", "placement", "--data", str(setup["data"]), "--runs",
                     str(setup["runs"]["ours"]), "--reuse", str(tmp_path / "nope.json"), "--no-progress"]) == 2
    assert "nope.json does not exist" in capsys.readouterr().err


def _both(setup, tmp_path) -> tuple[dict, str]:
    """A report of ours and b-bbox (b-bbox scored, ours reused from the first report)."""
    both = tmp_path / "both.json"
    assert cli.main(["eval", "--task", "placement", "--data", str(setup["data"]), "--runs",
                     str(setup["runs"]["ours"]), str(setup["runs"]["b-bbox"]), "--out", str(both),
                     "--reuse", str(setup["first"]), "--no-progress", "--threads", "2"]) == 0
    return json.loads(both.read_text()), str(both)


def test_carry_over_keeps_a_method_whose_checkpoint_is_gone(setup, monkeypatch, tmp_path, capsys):
    earlier, path = _both(setup, tmp_path)
    step = earlier["runs"][0]["step"]
    calls = _scored(monkeypatch)
    # only b-bbox is evaluated now: ours' checkpoint is "gone"
    report = _evaluate(setup, [setup["runs"]["b-bbox"]], [(path, earlier)], carry_over=step)
    assert calls == []                                          # b-bbox reused, ours carried
    assert [r["method"] for r in report["runs"]] == ["ours", "b-bbox"]   # METHODS order
    ours = report["runs"][0]
    assert ours["carried_over"] is True and ours["reused_from"] == path
    assert _text(ours["metrics"]) == _text(earlier["runs"][0]["metrics"])
    assert ours["per_trial"] == earlier["runs"][0]["per_trial"]
    assert "carried over" in capsys.readouterr().err
    # without the flag the report holds what was evaluated now only
    alone = _evaluate(setup, [setup["runs"]["b-bbox"]], [(path, earlier)])
    assert [r["method"] for r in alone["runs"]] == ["b-bbox"]


@pytest.mark.parametrize("change", ["label", "subset", "step", "seed"])
def test_carry_over_refuses_other_trials_labels_or_steps(setup, tmp_path, change):
    earlier, path = _both(setup, tmp_path)
    earlier = copy.deepcopy(earlier)
    step, kw = earlier["runs"][0]["step"], {}
    if change == "label":                                       # one label of ours' entry differs
        labels = earlier["runs"][0]["per_trial"]["train_cat_test_shape"]["label"]
        labels[-1] = 1 - labels[-1]
    elif change == "subset":
        kw["max_trials"] = 20
    elif change == "step":                                      # ours' entry is of another step
        step += 1
    elif change == "seed":
        kw["seed"] = 3
    report = _evaluate(setup, [setup["runs"]["b-bbox"]], [(path, earlier)], carry_over=step, **kw)
    assert [r["method"] for r in report["runs"]] == ["b-bbox"]


def test_carry_over_needs_a_reuse_report(setup, capsys):
    assert cli.main(["eval", "--task", "placement", "--data", str(setup["data"]), "--runs",
                     str(setup["runs"]["ours"]), "--carry-over", "2", "--no-progress"]) == 2
    assert "--carry-over needs --reuse" in capsys.readouterr().err
