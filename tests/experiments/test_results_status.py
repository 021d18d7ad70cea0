"""run_status: where a results run stands, read from its split manifests and log.csv files."""

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.results_fixtures import make_run

from experiments.records_io import Records
from experiments.run_status import (
    RECENT_ROWS,
    describe_targets,
    main,
    render,
    run_status,
    split_status,
    task_targets,
)
from o2o_core.data.manifest import write_manifest
from o2o_core.training.convergence import ConvergenceRule
from o2o_core.training.logger import TrainLogger

ROOT = Path(__file__).resolve().parents[2]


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
    out = subprocess.run(["bash", str(ROOT / "experiments" / "pipeline.sh"), "status", "placement", "pushing"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "2000 trials" in out.stdout and "of 20000 positives" in out.stdout      # the script's target
    assert "pushing\n  validation train_cat_test_shape  not started" in out.stdout
    assert out.stdout.startswith(f"data       {tmp_path / 'data'}\neval data  {tmp_path / 'data-eval'}\n"
                                 f"runs       {tmp_path / 'runs'}\n")            # where the run's directories are


def test_an_unknown_task_is_a_clear_error(capsys):
    assert main(["--data", "x", "shelving"]) == 2
    assert "unknown task" in capsys.readouterr().err


def test_a_split_in_progress_has_its_latest_rate_and_the_hours_to_its_target(tmp_path):
    split = tmp_path / "data" / "fitting" / "train_cat_train_shape"
    write_manifest(split, {"task": "fitting", "split": "train_cat_train_shape", "trials": 1000, "positives": 100,
                           "runs": [{"trials_per_s": 2.0}, {"trials_per_s": 5.0}]})     # the latest run counts
    (train,) = [s for s in split_status(_records(tmp_path), "fitting", 400, 50) if s["use"] == "training"]
    # 300 positives to go at 10 % -> 3000 trials at 5 trials/s -> 600 s
    assert train["trials_per_s"] == 5.0 and train["hours_left"] == pytest.approx(600 / 3600)
    (done,) = [s for s in split_status(_records(tmp_path), "fitting", 100, 50) if s["use"] == "training"]
    assert done["hours_left"] is None


def test_a_split_past_its_target_still_has_the_rest_of_its_wave_and_never_more_than_its_cap(tmp_path):
    split = tmp_path / "data" / "fitting" / "train_cat_train_shape"

    def training(**manifest):
        write_manifest(split, {"task": "fitting", "split": "train_cat_train_shape", **manifest})
        (row,) = [s for s in split_status(_records(tmp_path), "fitting", 100, 50) if s["use"] == "training"]
        return row

    wave = {"trials_per_s": 5.0, "wave_trials": 4000, "max_trials": 9000}
    # 150 positives of 100: the target is reached, but datagen runs its wave to 4000 trials
    row = training(trials=1000, positives=150, complete=False, runs=[wave])
    assert row["hours_left"] == pytest.approx(3000 / 5.0 / 3600)
    assert "target reached, the rest of its wave, 5.0 trials/s, ~0.2 h left" in render("fitting", [row], [])
    # finished (complete): nothing left, whatever the wave said
    assert training(trials=1000, positives=150, complete=True, runs=[wave])["hours_left"] is None
    # finished short of the target: the cap stopped it, and the line says so
    row = training(trials=9000, positives=90, complete=True, runs=[wave])
    assert row["hours_left"] is None and "done, short of its target: stopped by its trial cap" in render(
        "fitting", [row], [])
    # short of the target at 1 %: 10 000 trials needed, but the cap stops it at 9 000
    row = training(trials=1000, positives=10, complete=False, runs=[wave])
    assert row["hours_left"] == pytest.approx(8000 / 5.0 / 3600)
    # a manifest from before waves were recorded: the positives alone, as before
    row = training(trials=1000, positives=50, complete=False, runs=[{"trials_per_s": 5.0}])
    assert row["hours_left"] == pytest.approx(1000 / 5.0 / 3600)


def test_the_other_methods_train_to_ours_stop_and_say_how_long_they_have_left(tmp_path):
    truth = make_run(tmp_path)
    records = _records(tmp_path)
    # ours below min_steps: the others wait for its stop
    runs = {r["method"]: r for r in run_status(records, "placement", ConvergenceRule(min_steps=5000))}
    assert {runs[m]["verdict"] for m in runs if m != "ours"} == {"after ours"}
    rows = truth["logs"][("placement", "ours")][-RECENT_ROWS:]
    want = (rows[-1]["wall_s"] - rows[0]["wall_s"]) / (rows[-1]["step"] - rows[0]["step"])
    assert runs["ours"]["seconds_per_step"] == pytest.approx(want)
    assert runs["ours"]["logged_step"] == 650                          # one row past its last validation
    assert runs["ours"]["hours_left"] == pytest.approx((5000 - 650) * want / 3600)
    # ours converged at 600 (any slope passes); b-bbox restarted and logged up to step 300 only
    b_bbox = tmp_path / "runs" / "placement-b-bbox"
    (b_bbox / "log.csv").unlink()
    logger = TrainLogger(b_bbox, tensorboard=False)
    for step in range(50, 301, 50):
        logger.log(step, wall_s=2.0 * step, loss=0.5, **({"val_ap": 0.6} if step % 100 == 0 else {}))
    logger.close()
    rule = ConvergenceRule(min_steps=100, max_slope=math.inf)
    runs = {r["method"]: r for r in run_status(records, "placement", rule)}
    assert runs["ours"]["verdict"] == "converged" and runs["ours"]["hours_left"] is None
    assert runs["b-posnor"]["verdict"] == "done"                        # at 600 already
    assert runs["b-bbox"]["verdict"] == 600 and runs["b-bbox"]["seconds_per_step"] == pytest.approx(2.0)
    assert runs["b-bbox"]["hours_left"] == pytest.approx(300 * 2.0 / 3600)


def test_targets_take_a_default_and_per_task_exceptions():
    assert task_targets("20000,pushing=10000") == {"placement": 20000, "fitting": 20000, "pushing": 10000,
                                                   "stacking": 20000}
    assert task_targets("placement=1,fitting=2,pushing=3,stacking=4")["stacking"] == 4
    assert describe_targets(task_targets("1000,pushing=500")) == "1000 (pushing: 500)"
    assert describe_targets(task_targets("7")) == "7"
    for bad, message in (("pushing=10", "no value for"), ("x", "bad positives target"),
                         ("0", "must be >= 1"), ("shelving=4,5", "unknown task")):
        with pytest.raises(ValueError, match=message):
            task_targets(bad)


def test_a_split_still_being_generated_is_not_ready(tmp_path):
    """`data-ready` (the pipeline's gate before training) waits for o2o datagen to finish its
    wave, even where the positives already passed the target."""
    from o2o_core.data.manifest import read_manifest

    make_run(tmp_path)
    env = {"DATA": str(tmp_path / "data"), "EVAL_DATA": str(tmp_path / "data-eval"), "RUNS": str(tmp_path / "runs"),
           "PY": sys.executable, "PATH": "/usr/bin:/bin", "TRAIN_POSITIVES": "1", "EVAL_POSITIVES": "1",
           "VAL_POSITIVES": "1"}

    def ready() -> int:
        return subprocess.run(["bash", str(ROOT / "experiments" / "pipeline.sh"), "data-ready", "placement"],
                              capture_output=True, text=True, env=env, timeout=120).returncode

    assert ready() == 0                                    # manifests without the flag: finished (older runs)
    split = tmp_path / "data" / "placement" / "train_cat_train_shape"
    manifest = read_manifest(split)
    write_manifest(split, {**manifest, "complete": False})
    assert ready() == 1
    (train,) = [s for s in split_status(_records(tmp_path), "placement", 1, 1) if s["use"] == "training"]
    assert train["complete"] is False
    write_manifest(split, {**manifest, "complete": True})
    assert ready() == 0


def test_cap_factor_sets_where_a_split_short_of_its_positives_stops(tmp_path):
    """A split whose positives fall short stops at CAP_FACTOR times its first wave (by
    default 3, pushing's 7); CAP_FACTOR_<TASK> sets it for one task, and data-ready waits
    for the raised cap."""
    def manifest(root, split, trials, positives):
        write_manifest(tmp_path / root / "pushing" / split, {"task": "pushing", "split": split, "trials": trials,
                                                            "positives": positives, "complete": True})

    manifest("data", "train_cat_test_shape", 1200, 90)
    manifest("data", "train_cat_train_shape", 500, 40)
    manifest("data-eval", "train_cat_test_shape", 700, 60)
    # 50 positives at pushing's expected 8.5 % -> a first wave of 600 trials -> cap 1800 (x3)
    manifest("data-eval", "test_cat", 1800, 20)
    env = {"DATA": str(tmp_path / "data"), "EVAL_DATA": str(tmp_path / "data-eval"), "RUNS": str(tmp_path / "runs"),
           "PY": sys.executable, "PATH": "/usr/bin:/bin", "TRAIN_POSITIVES_PUSHING": "40",
           "EVAL_POSITIVES_PUSHING": "50", "VAL_POSITIVES_PUSHING": "90"}

    def ready(**extra) -> int:
        return subprocess.run(["bash", str(ROOT / "experiments" / "pipeline.sh"), "data-ready", "pushing"],
                              capture_output=True, text=True, env=env | extra, timeout=120).returncode

    assert ready(CAP_FACTOR_PUSHING="3") == 0 and ready(CAP_FACTOR="3") == 0
    assert ready() == 1                                    # pushing's default 7: cap 4200, not yet
    assert ready(CAP_FACTOR_PUSHING="5") == 1 and ready(CAP_FACTOR="5") == 1      # cap 3000: not yet
    manifest("data-eval", "test_cat", 3000, 30)
    assert ready(CAP_FACTOR_PUSHING="5") == 0 and ready() == 1
    manifest("data-eval", "test_cat", 4200, 40)
    assert ready() == 0


def test_the_methods_the_recipe_cuts_stay_out_of_train_others_and_eval():
    """experiments/pipeline.sh's methods_other leaves the methods METHODS_CUT names (the
    recipe's cut unless the environment sets it; "" none) out of train-others and eval."""
    from experiments.recipe import Recipe, cut_spec

    script = (ROOT / "experiments" / "pipeline.sh").read_text()
    function = re.search(r"^methods_other\(\) \{.*?^}", script, re.S | re.M).group(0)

    def others(task, cut):
        return subprocess.run(["bash", "-c", f'set -euo pipefail\n{function}\nmethods_other {task}'],
                              capture_output=True, text=True, timeout=30, check=True,
                              env={"PATH": "/usr/bin:/bin", "METHODS_CUT": cut,
                                   "METHODS_OTHER": "b-posnor b-bbox b-3branch ablated"}).stdout.split()
    recipe = Recipe.load(env={})
    assert recipe.cut["pushing"]                       # the run's cut: pushing's other methods
    for task in ("placement", "fitting", "pushing", "stacking"):
        assert others(task, cut_spec(recipe.cut)) == [m for m in ("b-posnor", "b-bbox", "b-3branch", "ablated")
                                                      if m not in recipe.cut[task]]
    assert others("pushing", "") == ["b-posnor", "b-bbox", "b-3branch", "ablated"]
    assert others("fitting", "pushing=b-bbox,fitting=b-posnor+ablated") == ["b-bbox", "b-3branch"]


def test_cut_methods_parses_and_refuses_what_it_cannot_mean():
    from experiments.recipe import cut_methods

    assert cut_methods("") == {t: () for t in ("placement", "fitting", "pushing", "stacking")}
    assert cut_methods("pushing=ablated+b-bbox")["pushing"] == ("b-bbox", "ablated")     # METHODS order
    for bad, message in (("pushing=ours", "never cut"), ("pushing=b-box", "unknown method"),
                         ("pushing", "bad cut"), ("shelving=b-bbox", "unknown task"), ("pushing=", "none named")):
        with pytest.raises(ValueError, match=message):
            cut_methods(bad)


def test_a_cut_method_is_listed_as_cut(tmp_path):
    make_run(tmp_path)
    runs = {r["method"]: r for r in run_status(_records(tmp_path), "fitting", ConvergenceRule(min_steps=500),
                                               ("b-bbox",))}
    assert runs["b-bbox"]["verdict"] == "cut" and runs["b-posnor"]["verdict"] == "after ours"
    (tmp_path / "runs" / "fitting-b-bbox" / "log.csv").unlink()                  # cut before it trained
    runs = run_status(_records(tmp_path), "fitting", ConvergenceRule(min_steps=500), ("b-bbox",))
    assert [r["verdict"] for r in runs if r["method"] == "b-bbox"] == ["cut"]
    assert main(["fitting", "--data", str(tmp_path / "data"), "--eval-data", str(tmp_path / "data-eval"),
                 "--runs", str(tmp_path / "runs"), "--min-steps", "500", "--cut", "fitting=b-bbox"]) == 0


def test_a_cosine_run_trains_to_its_horizon_whatever_the_slope_test_says(tmp_path):
    """A run on the cosine schedule has a fixed budget (its lr_horizon): the status says
    "train to the horizon" even where the slope test alone would call it converged."""
    import json

    make_run(tmp_path)
    records = _records(tmp_path)
    rule = ConvergenceRule(min_steps=100, max_slope=math.inf)           # any slope passes
    runs = {r["method"]: r for r in run_status(records, "placement", rule)}
    assert runs["ours"]["verdict"] == "converged"                       # a step-schedule run
    meta_path = tmp_path / "runs" / "placement-ours" / "checkpoint.json"
    meta = json.loads(meta_path.read_text())
    meta["extra"]["train_config"].update(lr_schedule="cosine", lr_horizon=4000)
    meta_path.write_text(json.dumps(meta))
    runs = {r["method"]: r for r in run_status(records, "placement", rule)}
    assert runs["ours"]["verdict"] == 4000
    assert {runs[m]["verdict"] for m in runs if m != "ours"} == {"after ours"}
