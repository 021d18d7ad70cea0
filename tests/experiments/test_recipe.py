"""experiments/recipe.py: the run's one recipe, its environment overrides, and the stages
that read it (experiments/pipeline.sh, run_status, results_page)."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from experiments.recipe import RECIPE_FILE, Recipe, cut_spec, targets_spec
from experiments.run_status import add_run_arguments, run_arguments, task_targets

ROOT = Path(__file__).resolve().parents[2]
TASKS = ("placement", "fitting", "pushing", "stacking")


def _shell(env: dict) -> dict[str, str]:
    """The assignments ``python -m experiments.recipe shell`` prints, as bash reads them."""
    out = subprocess.run(["bash", "-c", 'eval "$(' + sys.executable + ' -m experiments.recipe shell)"; '
                          'for v in TARGETS_TRAINING SIZE_TRAINING_PUSHING SIZE_EVALUATION_PLACEMENT '
                          'METHODS_CUT DATA RUNS POINTS MIN_STEPS; do echo "$v=${!v}"; done'],
                         capture_output=True, text=True, timeout=60, cwd=ROOT, env={"PATH": "/usr/bin:/bin", **env})
    assert out.returncode == 0, out.stderr
    return dict(line.split("=", 1) for line in out.stdout.splitlines())


def test_split_sizes_are_first_waves_at_the_expected_rate_capped_in_waves():
    recipe = Recipe.load(env={})
    placement = recipe.split_size("training", "placement")      # 20000 positives at 45 %
    assert (placement.trials, placement.target_positives, placement.max_trials) == (44500, 20000, 133500)
    pushing = recipe.split_size("evaluation", "pushing")         # 500 at 8.5 %: 5883 -> 5900, cap x7
    assert (pushing.trials, pushing.max_trials) == (5900, 7 * 5900)
    assert pushing.flags() == ["--trials", "5900", "--target-positives", "500", "--max-trials", "41300"]


def test_a_first_wave_that_divides_exactly_is_not_rounded_up(tmp_path):
    raw = yaml.safe_load(RECIPE_FILE.read_text())
    raw["positives"]["validation"] = {"default": 450}
    raw["expected_positive_rate"]["placement"] = 0.45               # 450 / 0.45 = 1000 trials exactly
    path = tmp_path / "recipe.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert Recipe.load(path, env={}).split_size("validation", "placement").trials == 1000


def test_environment_overrides_reach_the_recipe_per_task_first():
    env = {"TRAIN_POSITIVES": "5", "TRAIN_POSITIVES_PUSHING": "77", "CAP_FACTOR_FITTING": "9", "MIN_STEPS": "100",
           "METHODS_CUT": ""}
    recipe = Recipe.load(env=env)
    assert recipe.targets("training") == {"placement": 5, "fitting": 5, "pushing": 77, "stacking": 5}
    assert recipe.cap_factor["fitting"] == 9 and recipe.cap_factor["placement"] == 3
    assert recipe.min_steps == 100 and recipe.max_steps == 40000
    assert all(not methods for methods in recipe.cut.values())          # set but empty: nothing cut
    assert Recipe.load(env={}).cut["pushing"] == ("b-posnor", "b-bbox", "b-3branch", "ablated")


def test_the_data_lives_under_the_cache_unless_overridden(tmp_path):
    recipe = Recipe.load(env={"O2O_CACHE": str(tmp_path)})
    assert (recipe.data, recipe.eval_data, recipe.runs) == (tmp_path / "data", tmp_path / "data-eval",
                                                            tmp_path / "runs")
    assert Recipe.load(env={"HOME": str(tmp_path)}).data.parent.name == "o2o-afford"
    moved = Recipe.load(env={"O2O_CACHE": str(tmp_path), "DATA": "elsewhere", "RUNS": str(tmp_path / "r")})
    assert moved.data == Path("elsewhere") and moved.runs == tmp_path / "r" and moved.eval_data == tmp_path / "data-eval"


def test_the_shell_form_is_what_the_recipe_says(tmp_path):
    got = _shell({"O2O_CACHE": str(tmp_path), "TRAIN_POSITIVES_PUSHING": "77"})
    recipe = Recipe.load(env={"O2O_CACHE": str(tmp_path), "TRAIN_POSITIVES_PUSHING": "77"})
    assert got["TARGETS_TRAINING"] == targets_spec(recipe.targets("training")) and "pushing=77" in got["TARGETS_TRAINING"]
    assert got["SIZE_TRAINING_PUSHING"] == " ".join(recipe.split_size("training", "pushing").flags())
    assert got["SIZE_EVALUATION_PLACEMENT"] == "--trials 2300 --target-positives 1000 --max-trials 6900"
    assert got["METHODS_CUT"] == cut_spec(recipe.cut) == "pushing=b-posnor+b-bbox+b-3branch+ablated"
    assert got["DATA"] == str(tmp_path / "data") and got["POINTS"] == "--points 1024 --object-points 256"
    assert _shell({"METHODS_CUT": ""})["METHODS_CUT"] == ""


def test_run_status_and_the_page_default_to_the_recipe(monkeypatch):
    monkeypatch.setenv("EVAL_POSITIVES_STACKING", "333")
    monkeypatch.setenv("MAX_STEPS", "123")
    parser = argparse.ArgumentParser()
    add_run_arguments(parser)
    train, evaluation, rule, cut = run_arguments(parser.parse_args([]))
    recipe = Recipe.load()
    assert train == recipe.targets("training") and evaluation["stacking"] == 333
    assert rule.max_steps == 123 and rule.min_steps == recipe.min_steps
    assert cut == {t: recipe.cut.get(t, ()) for t in TASKS}
    assert task_targets(targets_spec(train)) == train


def test_the_pipeline_holds_no_number_of_the_recipe():
    """The per-task numbers live in recipe.yaml alone: the script names none of them."""
    script = (ROOT / "experiments" / "pipeline.sh").read_text()
    code = "\n".join(line.split("#", 1)[0] for line in script.splitlines())
    for literal in ("20000", "10000", "1000", "500", "0.45", "0.085", "5000", "40000", "250", "1024",
                    "pushing=", "b-posnor"):
        assert not re.search(rf"(?<![\w.]){re.escape(literal)}(?![\w.])", code), literal


def test_an_unknown_task_in_the_recipe_is_an_error(tmp_path):
    raw = yaml.safe_load(RECIPE_FILE.read_text())
    raw["cap_factor"]["shelving"] = 2
    path = tmp_path / "recipe.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ValueError, match="shelving"):
        Recipe.load(path, env={})
