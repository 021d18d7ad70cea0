"""experiments.budget: the run's machine-hours from recorded rates, checked by hand on a
constructed records directory (manifests with generation runs, training logs)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiments.budget import estimate, positives_per_second, render
from experiments.recipe import Recipe
from experiments.records_io import Records


def _manifest(root: Path, task: str, split: str, trials: int, positives: int, runs=()) -> None:
    d = root / task / split
    d.mkdir(parents=True)
    d.joinpath("manifest.json").write_text(json.dumps(
        {"trials": trials, "positives": positives, "complete": True,
         "runs": [{"trials": t, "wall_s": w, "workers": 2} for t, w in runs]}))


def _log(runs: Path, name: str, rows, threads: int) -> None:
    d = runs / name
    d.mkdir(parents=True)
    d.joinpath("log.csv").write_text("step,wall_s,lr,loss\n" + "".join(f"{s},{w},0.001,0.5\n" for s, w in rows))
    d.joinpath("checkpoint.json").write_text(json.dumps({"extra": {"train_config": {"threads": threads}}}))


@pytest.fixture()
def setting(tmp_path):
    rec = tmp_path / "records"
    # placement's records: training 10 000 trials, 5 000 positives, in 2 runs of 1 000 s each
    _manifest(rec / "data", "placement", "train_cat_train_shape", 10000, 5000, [(6000, 1000.0), (4000, 1000.0)])
    _manifest(rec / "data", "placement", "train_cat_test_shape", 1000, 500, [(1000, 100.0)])
    _manifest(rec / "data-eval", "placement", "train_cat_test_shape", 2000, 1000, [(2000, 400.0)])
    # held-out categories: a torn run (0 trials) must not count
    _manifest(rec / "data-eval", "placement", "test_cat", 3000, 1000, [(3000, 600.0), (0, 5.0)])
    _log(rec / "runs", "placement-ours", [(50, 40.0), (1000, 800.0)], threads=2)     # 1.6 CPU-s/step
    _log(rec / "runs", "placement-b-bbox", [(1000, 500.0)], threads=1)                # 0.5 CPU-s/step
    data, eval_data = tmp_path / "data", tmp_path / "data-eval"
    # already generated: 1 000 of placement's training positives
    _manifest(data, "placement", "train_cat_train_shape", 2000, 1000, [(2000, 300.0)])
    env = {"DATA": str(data), "EVAL_DATA": str(eval_data), "RUNS": str(tmp_path / "runs"),
           "TRAIN_POSITIVES": "3000", "VAL_POSITIVES": "500", "EVAL_POSITIVES": "1000",
           "METHODS_OTHER": "b-bbox", "METHODS_CUT": "", "PARALLEL": "2", "THREADS": "1"}
    recipe = Recipe.load(env=env)
    recipe = Recipe(**{**recipe.__dict__, "tasks": ("placement",)})
    return recipe, Records.at(rec)


def test_positives_per_second_counts_every_run_with_trials():
    m = {"trials": 3000, "positives": 1000, "runs": [{"trials": 3000, "wall_s": 600.0}, {"trials": 0, "wall_s": 5.0}]}
    assert positives_per_second(m) == pytest.approx(1000 / 3000 * 3000 / 600)
    assert positives_per_second({"trials": 0, "positives": 0, "runs": []}) is None


def test_the_estimate_prices_what_is_left_at_the_recorded_rates(setting):
    recipe, rates = setting
    result = estimate(recipe, rates, steps=2000, eval_trials_per_s=100.0)
    by_split = {(c["use"], c["split"]): c for c in result["splits"]}
    # training: 2 000 positives missing at 5000/2000 = 2.5 positives/s -> 800 s
    train = by_split[("training", "train_cat_train_shape")]
    assert train["have_positives"] == 1000
    assert train["hours"] == pytest.approx(800 / 3600)
    # validation: 500 missing at 500/100 = 5 positives/s -> 100 s
    assert by_split[("validation", "train_cat_test_shape")]["hours"] == pytest.approx(100 / 3600)
    # evaluation: 1000 at 1000/400 = 2.5/s -> 400 s; held-out categories 1000 at 1000/600 -> 600 s
    assert by_split[("evaluation", "train_cat_test_shape")]["hours"] == pytest.approx(400 / 3600)
    assert by_split[("evaluation", "test_cat")]["hours"] == pytest.approx(600 / 3600)
    # training: ours 1.6 CPU-s/step and b-bbox 0.5, 2000 steps, two runs at a time
    cpu = {c["method"]: c["cpu_hours"] for c in result["training"]}
    assert cpu == pytest.approx({"ours": 1.6 * 2000 / 3600, "b-bbox": 0.5 * 2000 / 3600})
    assert result["hours"]["training"] == pytest.approx((1.6 + 0.5) * 2000 / 3600 / 2)
    # evaluation: 2 methods x (2000 + 3000) recorded evaluation trials at 100/s
    assert result["eval_trials"] == 10000
    assert result["hours"]["evaluation"] == pytest.approx(100 / 3600)
    assert result["hours"]["total"] == pytest.approx(
        (800 + 100 + 400 + 600) / 3600 + (1.6 + 0.5) * 2000 / 3600 / 2 + 100 / 3600)
    assert result["unpriced"] == []
    assert "fits" in render(result, budget_hours=40)


def test_the_trial_cap_bounds_a_split_and_a_missing_record_is_not_guessed(setting, tmp_path):
    recipe, rates = setting
    # a cap of 3000 trials with 2000 already made leaves 1000 trials = 500 positives' worth
    recipe = Recipe(**{**recipe.__dict__, "cap_factor": {**recipe.cap_factor, "placement": 1},
                       "positive_rate": {**recipe.positive_rate, "placement": 1.0}})
    assert recipe.split_size("training", "placement").max_trials == 3000
    result = estimate(recipe, rates, steps=10)
    train = next(c for c in result["splits"] if c["use"] == "training")
    assert train["hours"] == pytest.approx(1000 / 2 / 2.5 / 3600)
    empty = Records.at(tmp_path / "no-records")
    result = estimate(recipe, empty, steps=10)
    assert all(c["hours"] is None for c in result["splits"] if c["have_positives"] < c["target_positives"])
    assert "placement test_cat (evaluation)" in result["unpriced"]
    assert "placement ours (training)" in result["unpriced"]
    assert "not priced" in render(result, budget_hours=40)
