"""The recipe A/B's judging (experiments/recipe_ab.py): paired margins against the reference
arm on the held-out shapes only, the verdicts, and the runs' command lines."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from experiments import recipe_ab
from experiments.recipe import Recipe

AB = {"steps": 100, "every": 50, "seeds": [0, 1], "reference": "before", "second_seed_below": 2.0,
      "arms": {"before": ["--sampler", "category-balanced"], "natural": ["--sampler", "natural"],
               "same": ["--sampler", "category-balanced", "--lr-schedule", "step"]}}


@pytest.fixture
def recipe(tmp_path):
    base = Recipe.load(env={"RUNS": str(tmp_path / "runs"), "DATA": str(tmp_path / "data"),
                            "EVAL_DATA": str(tmp_path / "data-eval")})
    return dataclasses.replace(base, recipe_ab=AB)


def _entry(recipe, arm, seed, scores, labels, split=recipe_ab.SPLIT):
    trials = list(range(len(labels)))
    return {"run": str(recipe_ab.run_dir(recipe, "placement", arm, seed)), "method": "ours",
            "per_trial": {split: {"trial": trials, "label": labels.tolist(), "score": scores.tolist()}}}


def _labels(n=600, seed=0):
    return (np.random.default_rng(seed).random(n) < 0.3).astype(int)


def test_a_better_arm_is_adopted_and_an_equal_one_is_not(recipe):
    labels = _labels()
    rng = np.random.default_rng(1)
    weak = {s: 0.6 * rng.random(len(labels)) + 0.4 * labels * rng.random(len(labels)) for s in (0, 1)}
    strong = {s: 0.3 * rng.random(len(labels)) + 0.7 * labels for s in (0, 1)}
    runs = [_entry(recipe, "before", s, weak[s], labels) for s in (0, 1)]
    runs += [_entry(recipe, "natural", s, strong[s], labels) for s in (0, 1)]
    runs += [_entry(recipe, "same", s, weak[s], labels) for s in (0, 1)]
    result = recipe_ab.compare(recipe, {"task": "placement", "runs": runs})

    natural = result["arms"]["natural"]["pooled"]
    assert natural["ap"]["margin"] > 10 and natural["ap"]["interval"][0] > 0
    assert natural["verdict"] == "adopt"
    same = result["arms"]["same"]["pooled"]
    assert same["ap"]["margin"] == pytest.approx(0.0)
    assert same["ap"]["interval"][0] <= 0 <= same["ap"]["interval"][1]
    assert same["verdict"] == "no gain shown"          # two seeds on record: no second seed asked
    assert "pooled" not in result["arms"]["before"]
    assert result["positives"] == int(labels.sum())
    assert "| natural | 0,1 |" in recipe_ab.markdown(result)


def test_a_small_margin_with_one_seed_asks_for_a_second(recipe):
    labels = _labels()
    rng = np.random.default_rng(2)
    base = rng.random(len(labels)) + 0.5 * labels
    nudged = base + 0.01 * labels * rng.random(len(labels))         # a fraction of a point better
    runs = [_entry(recipe, "before", 0, base, labels), _entry(recipe, "natural", 0, nudged, labels)]
    pooled = recipe_ab.compare(recipe, {"task": "placement", "runs": runs})["arms"]["natural"]["pooled"]
    assert abs(pooled["ap"]["margin"]) < 2
    assert pooled["seeds"] == [0]
    # every positive a little higher: the interval lies above 0, and one seed still does not
    # decide a margin under 2 points
    assert pooled["ap"]["interval"][0] > 0
    assert pooled["verdict"] == "needs a second seed"


def test_pooling_averages_each_trial_over_seeds(recipe):
    labels = np.array([1, 0, 1, 0, 0, 1, 0, 0])
    a0 = np.array([0.9, 0.8, 0.1, 0.2, 0.3, 0.7, 0.1, 0.6])
    a1 = np.array([0.1, 0.2, 0.9, 0.3, 0.1, 0.8, 0.2, 0.1])
    ref = np.linspace(0, 1, 8)
    runs = [_entry(recipe, "before", s, ref, labels) for s in (0, 1)]
    runs += [_entry(recipe, "natural", 0, a0, labels), _entry(recipe, "natural", 1, a1, labels)]
    result = recipe_ab.compare(recipe, {"task": "placement", "runs": runs})
    from o2o_core.evaluation.metrics import average_precision
    expected = 100 * (average_precision((a0 + a1) / 2, labels) - average_precision(ref, labels))
    assert result["arms"]["natural"]["pooled"]["ap"]["margin"] == pytest.approx(expected)


def test_only_the_held_out_shapes_are_read(recipe):
    labels = _labels()
    rng = np.random.default_rng(3)
    runs = [_entry(recipe, "before", 0, rng.random(len(labels)), labels),
            _entry(recipe, "natural", 0, labels + 0.1 * rng.random(len(labels)), labels, split="test_cat")]
    result = recipe_ab.compare(recipe, {"task": "placement", "runs": runs})
    assert "natural" not in result["arms"]                  # its scores are of test_cat only
    runs.append({"run": "/elsewhere/placement-ours", "method": "ours",
                 "per_trial": {recipe_ab.SPLIT: {"trial": [0], "label": [1], "score": [1.0]}}})
    assert set(recipe_ab.compare(recipe, {"task": "placement", "runs": runs})["arms"]) == {"before"}
    with pytest.raises(SystemExit, match="reference arm"):
        recipe_ab.compare(recipe, {"task": "placement", "runs": runs[1:]})


def test_train_command_resumes_a_started_run_and_skips_finished_ones(recipe):
    run = recipe_ab.run_dir(recipe, "placement", "natural", 1)
    cmd = recipe_ab.train_command(recipe, "placement", "natural", 1)
    assert "--resume" not in cmd
    assert cmd[cmd.index("--steps") + 1] == "100" and cmd[cmd.index("--seed") + 1] == "1"
    assert cmd[-2:] == ["--sampler", "natural"]
    run.mkdir(parents=True)
    (run / "train_state.pt").write_bytes(b"")
    assert recipe_ab.train_command(recipe, "placement", "natural", 1)[-1] == "--resume"
    (run / "checkpoint.json").write_text('{"format": "o2o-checkpoint", "extra": {"step": 100}}')
    assert recipe_ab.last_step(run) == 100
    with pytest.raises(SystemExit, match="unknown arm"):
        recipe_ab.runs_wanted(recipe, ["nope"])


BN = {**AB, "bn_arms": {"natural-bn": {"from": "natural", "batches": 5}}}


def test_a_bn_arm_is_judged_against_the_reference_and_against_its_source(recipe):
    recipe = dataclasses.replace(recipe, recipe_ab=BN)
    labels = _labels()
    rng = np.random.default_rng(3)
    noise = rng.normal(0, 1, len(labels))
    runs = [_entry(recipe, "before", 0, labels + noise, labels),
            _entry(recipe, "natural", 0, labels + noise, labels),
            _entry(recipe, "natural-bn", 0, 2 * labels + noise, labels)]       # better than its source
    result = recipe_ab.compare(recipe, {"task": "placement", "runs": runs})
    bn = result["arms"]["natural-bn"]
    assert bn["flags"] == ["--sampler", "natural", "--bn-recompute", "5"]
    assert bn["vs_source"]["source"] == "natural" and bn["vs_source"]["ap"]["interval"][0] > 0
    assert "vs_source" not in result["arms"]["natural"]
    assert "`natural-bn` against `natural`" in recipe_ab.markdown(result)
    assert [a for a, _ in recipe_ab.runs_wanted(recipe)] == ["before", "natural", "same", "natural-bn"] * 2


def test_train_makes_a_bn_arm_only_from_a_finished_source(recipe, monkeypatch):
    import o2o_core.training.trainer as trainer

    recipe = dataclasses.replace(recipe, recipe_ab=BN)
    calls = []
    monkeypatch.setattr("o2o_core.data.TrialDataset", lambda path: path)
    monkeypatch.setattr("o2o_core.data.splits.split_path", lambda data, task, split: (task, split))
    monkeypatch.setattr(trainer, "recompute_checkpoint_batchnorm",
                        lambda ckpt, data, batches, out: calls.append((ckpt, batches, out)))
    source = recipe_ab.run_dir(recipe, "placement", "natural", 0)
    assert recipe_ab.derive_bn_arm(recipe, "placement", "natural-bn", 0) is False and not calls
    source.mkdir(parents=True)
    (source / "checkpoint.json").write_text('{"extra": {"step": 100}}')
    assert recipe_ab.derive_bn_arm(recipe, "placement", "natural-bn", 0) is True
    target = recipe_ab.run_dir(recipe, "placement", "natural-bn", 0)
    assert calls == [(source / "checkpoint", 5, target / "checkpoint")]
    target.mkdir(parents=True)
    (target / "checkpoint.json").write_text('{"extra": {"step": 100}}')
    assert recipe_ab.derive_bn_arm(recipe, "placement", "natural-bn", 0) is True and len(calls) == 1


def test_a_second_seed_trained_on_request_is_evaluated_and_judged(recipe):
    """The recipe asks for seed 0 only; `train --seeds 1` makes seed 1 of some arms, and
    eval, compare and status then count it (a margin under 2 points gets its second seed)."""
    recipe = dataclasses.replace(recipe, recipe_ab={**AB, "seeds": [0]})
    for arm in ("before", "natural"):
        recipe_ab.run_dir(recipe, "placement", arm, 1).mkdir(parents=True)
    (recipe.runs / "recipe-ab" / "placement-natural-sx").mkdir()               # not a seed
    assert recipe_ab.runs_on_record(recipe, "placement") == [
        ("before", 0), ("natural", 0), ("same", 0), ("before", 1), ("natural", 1), ("same", 1)]
    labels = _labels()
    noise = np.random.default_rng(5).normal(0, 1, (4, len(labels)))
    runs = [_entry(recipe, "before", 0, labels + noise[0], labels), _entry(recipe, "natural", 0, labels + noise[1], labels),
            _entry(recipe, "before", 1, labels + noise[2], labels), _entry(recipe, "natural", 1, labels + noise[3], labels)]
    pooled = recipe_ab.compare(recipe, {"task": "placement", "runs": runs})["arms"]["natural"]["pooled"]
    assert pooled["seeds"] == [0, 1]
    assert "seed 1: step 0" in recipe_ab.status(recipe, "placement")
