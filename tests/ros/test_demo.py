"""`o2o demo` end to end: node process + publisher process, PNGs, printed poses and latency.

Runs on the shipped demo scans (o2o_afford_ros/demo/data, made by sim_datagen) with
checkpoints written here from *seeded, untrained* models (build_model + save_checkpoint),
so it checks the demo's plumbing whether or not trained weights have shipped.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros
pytest.importorskip("rclpy")
pytest.importorskip("o2o_afford_msgs.msg")

from o2o_afford_ros.demo import scenes as demo_scenes


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    import torch

    from o2o_core.models import build_model
    from o2o_core.models.checkpoint import save_checkpoint

    out = tmp_path_factory.mktemp("demo_weights")
    paths = {}
    for seed, task in enumerate(demo_scenes.DEMO_TASKS):
        torch.manual_seed(seed)
        paths[task] = str(save_checkpoint(out / task, build_model("ours", "small", task), {})[0])
    return paths


def _o2o(args, tmp_path, timeout=300):
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.Random(os.getpid() + 7).randint(1, 100)))
    return subprocess.run([sys.executable, "-m", "o2o_core.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=tmp_path)


def test_shipped_demo_scans_are_complete():
    for task in demo_scenes.DEMO_TASKS:
        scene = demo_scenes.load_shipped(task)
        assert scene.scene_xyz.shape[1] == 3 and len(scene.scene_xyz) >= 1000
        assert scene.scene_normals is not None and len(scene.object_xyz) >= 100
        assert scene.meta["task"] == task and "sim_datagen" in scene.meta["generator"]


def test_demo_runs_end_to_end(weights, tmp_path):
    args = ["demo", "--source", "shipped", "--repeats", "1", "--out", str(tmp_path / "out")]
    for task, path in weights.items():
        args += ["--weights", f"{task}={path}"]
    run = _o2o(args, tmp_path)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    for task in demo_scenes.DEMO_TASKS:
        png = tmp_path / "out" / f"{task}.png"
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"== {task}" in run.stdout
    assert "#1 score" in run.stdout and "end-to-end latency" in run.stdout
    assert "node stopped cleanly" in run.stdout
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [t["task"] for t in summary["tasks"]] == list(demo_scenes.DEMO_TASKS)
    assert all(t["suggestions"] and t["latency_ms_median"] > 0 for t in summary["tasks"])


def test_demo_with_the_shipped_weights(tmp_path):
    """What `make demo` runs: no --weights, the shipped o2o_core/weights/<task>.safetensors."""
    from o2o_afford_ros.predictor_cache import shipped_weights

    missing = [str(shipped_weights(t)) for t in demo_scenes.DEMO_TASKS if not shipped_weights(t).is_file()]
    if missing:
        pytest.skip(f"shipped weights not in the repo yet: {', '.join(missing)}")
    run = _o2o(["demo", "--repeats", "1", "--out", str(tmp_path / "out")], tmp_path)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert all((tmp_path / "out" / f"{t}.png").is_file() for t in demo_scenes.DEMO_TASKS)


def test_demo_missing_weights_is_one_clear_line(tmp_path):
    run = _o2o(["demo", "--weights", str(tmp_path / "none.safetensors")], tmp_path, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0 and "not found" in run.stderr
