"""The shipped default weights (o2o_core/weights/) load and predict, stay within the size budget,
and docs/RESULTS.md names only commands and flags that the real `o2o` parsers accept."""

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from o2o_core.cli import build_parser
from o2o_core.tasks import TASK_NAMES

REPO = Path(__file__).resolve().parents[2]
WEIGHTS = REPO / "o2o_core" / "weights"
RESULTS = REPO / "docs" / "RESULTS.md"
BUDGET_BYTES = 30 * 2**20


def test_shipped_weights_exist_and_fit_the_budget():
    files = [WEIGHTS / f"{task}{suffix}" for task in TASK_NAMES for suffix in (".safetensors", ".json")]
    missing = [f.name for f in files if not f.is_file()]
    assert not missing, f"missing shipped weights: {missing}"
    total = sum(f.stat().st_size for f in WEIGHTS.iterdir() if f.is_file())
    assert total <= BUDGET_BYTES, f"o2o_core/weights holds {total / 2**20:.1f} MiB > 30 MiB"


@pytest.mark.parametrize("task", TASK_NAMES)
def test_default_predictor_loads_and_predicts(task):
    from o2o_core.inference import Predictor
    from o2o_core.training.synthetic import synthetic_scan

    meta = json.loads((WEIGHTS / f"{task}.json").read_text())
    assert meta["task"] == task and meta["method"] == "ours"
    assert meta["extra"]["step"] > 0 and meta["extra"]["data"]["positives"] > 0   # trained on real trials
    predictor = Predictor.default(task, device="cpu")
    assert predictor.task == task
    rng = np.random.default_rng(0)
    scene, normals, _, _ = synthetic_scan(rng, 1024)
    obj = (rng.uniform(-0.5, 0.5, size=(128, 3)) * [0.08, 0.08, 0.12]).astype(np.float32)
    result = predictor.predict(scene, obj, scene_normals=normals, num_seeds=64)
    heat = np.asarray(result.heatmap)
    assert heat.shape == (1024,) and np.isfinite(heat).all()
    assert heat.min() >= 0.0 and heat.max() <= 1.0 and heat.max() > 0.0


def _documented_commands(text: str) -> list[list[str]]:
    """Every line in a fenced code block of RESULTS.md that runs `o2o ...` (after an optional
    `nohup`/`timeout N`/env assignments), split like a shell would."""
    commands = []
    for block in re.findall(r"```(?:bash|sh|console)?\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            while words and (re.fullmatch(r"\w+=\S*", words[0]) or words[0] in ("nohup", "time")):
                words = words[1:]
            if words[:1] == ["timeout"]:
                words = words[2:]
            if words[:1] == ["o2o"]:
                commands.append(words[1:])
    return commands


def test_results_names_commands_that_exist():
    text = RESULTS.read_text()
    commands = _documented_commands(text)
    used = {c[0] for c in commands if c}
    assert {"datagen", "train", "eval"} <= used, f"RESULTS.md must show datagen, train and eval; has {sorted(used)}"
    parser = build_parser()
    for argv in commands:
        try:
            parser.parse_args(argv)
        except SystemExit:
            pytest.fail(f"docs/RESULTS.md: `o2o {' '.join(argv)}` is rejected by the o2o parser")
    for number in ("91.1", "95.2", "80.1", "86.3", "46.9", "43.1", "91.7", "90.8"):
        assert number in text, f"RESULTS.md lacks the paper's AP anchor {number}"
