"""Generation-level throughput: one build and one scan per scene, trials from its snapshot;
``o2o datagen --dry-run`` estimates the time to P positives from a pilot and writes nothing."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from o2o_core.evaluation.metrics import wilson_interval
from sim_datagen.generation import GenerationConfig
from sim_datagen.generation.pilot import estimate
from sim_datagen.generation.plan import plan_shards

TESTS = Path(__file__).resolve().parents[1]
FAKE = "helpers.datagen_fake_env:make_fake_env"


def test_each_scene_is_built_and_scanned_once_and_trials_restore_it(tmp_path, monkeypatch):
    """A real env in the shard function: no rebuild per trial, one scan per built scene."""
    from sim_datagen.camera import Camera
    from sim_datagen.envs.base import SceneInstance, TaskEnv
    from sim_datagen.generation.shard_worker import run_shard

    calls = {"build": 0, "scan": 0, "restore": 0}

    def counting(name, fn):
        def wrapper(*a, **k):
            calls[name] += 1
            return fn(*a, **k)
        return wrapper

    monkeypatch.setattr(TaskEnv, "_build_timed", counting("build", TaskEnv._build_timed))
    monkeypatch.setattr(Camera, "scan", counting("scan", Camera.scan))
    monkeypatch.setattr(SceneInstance, "restore", counting("restore", SceneInstance.restore))
    cfg = GenerationConfig(task="pushing", split="train_cat_train_shape", trials=6, out=str(tmp_path),
                           trials_per_shard=6, trials_per_scene=3, n_points=512, object_points=64,
                           camera={"backend": "open3d", "width": 96, "height": 96})
    shard = plan_shards(cfg, 6, 1)[0]
    summary = run_shard(shard)
    # scenes that came out of the build (a discarded build is never scanned)
    built = summary["scene_attempts"] - sum(v for k, v in summary["scene_discards"].items()
                                            if k not in ("empty_scan", "no_trials_sampled"))
    assert calls["build"] == summary["scene_attempts"]          # nothing rebuilt for a trial
    assert calls["scan"] == built and summary["scenes"] >= 2     # one scan per built scene
    simulated = summary["trials"] + sum(summary["discards"].values())
    assert calls["restore"] == 2 * simulated                      # before and after every trial


def test_estimate_follows_the_stated_model():
    pilot = {"trials": 200, "positives": 20, "trials_per_s_per_worker": 4.0, "setup_s": 3.0,
             "trials_per_cpu_s": 8.0}
    est = estimate(pilot, 1000, workers=2, ray_workers=50, cores=2)
    assert est["trials_needed"] == 10000
    assert est["local_s"] == pytest.approx(10000 / (4.0 * 2) + 3.0)
    assert est["ray_s"] == pytest.approx(10000 / (4.0 * 50) + 3.0)
    assert est["local_s_idle"] == pytest.approx(10000 / (8.0 * 2) + 3.0)       # the CPU-time rate
    lo, hi = wilson_interval(20, 200)
    assert lo < 0.1 < hi and est["local_s_95"][0] < est["local_s"] < est["local_s_95"][1]
    capped = estimate(pilot, 1000, workers=8, ray_workers=50, cores=2)   # 8 workers on 2 cores count as 2
    assert capped["effective_local_workers"] == 2 and capped["local_s"] == pytest.approx(est["local_s"])
    none = estimate({**pilot, "positives": 0}, 1000, workers=2, ray_workers=50, cores=2)
    assert none["trials_needed"] is None and "larger pilot" in none["note"]


def _datagen(*args):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "o2o_core.cli", "datagen", *args], capture_output=True,
                          text=True, env=env)


def test_dry_run_prints_an_estimate_and_writes_nothing(tmp_path):
    out = tmp_path / "data"
    r = _datagen("--task", "placement", "--split", "test_cat", "--target-positives", "500", "--dry-run",
                 "--workers", "2", "--out", str(out), "--env-factory", FAKE, "--points", "256",
                 "--image-size", "96", "--trials-per-scene", "20", "--pilot-scenes", "2", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert not out.exists()                                   # no shards, no manifest, no plan
    result = json.loads(r.stdout.strip().splitlines()[-1])
    pilot, est = result["pilot"], result["estimate"]
    assert result["dry_run"] and pilot["trials"] == 40 and 0 < pilot["positives"] < 40
    assert est["trials_needed"] == math.ceil(500 / (pilot["positives"] / pilot["trials"]))
    assert est["local_s"] > 0 and est["ray_s"] < est["local_s"] and "linear" in est["scaling"]
    assert pilot["cpu_s"] > 0 and est["local_s_idle"] > 0
    assert "nothing was written" in r.stdout


def test_dry_run_needs_target_positives_and_plain_runs_need_trials():
    r = _datagen("--task", "placement", "--split", "test_cat", "--dry-run")
    assert r.returncode == 2 and "--target-positives" in r.stdout + r.stderr
    r = _datagen("--task", "placement", "--split", "test_cat", "--out", "x")
    assert r.returncode == 2 and "--trials is required" in r.stdout + r.stderr
