"""o2o audit: the fast labels vs the slow reference-faithful re-simulation of the same trials."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim_datagen.generation.audit import SLOW_CONFIG, AuditConfig, plan_jobs, run_audit

TESTS = Path(__file__).resolve().parents[1]
FAKE = "helpers.datagen_fake_env:make_audit_fake_env"
SMALL = dict(split="test_cat", n_points=256, object_points=32, camera={"backend": "open3d", "width": 96,
                                                                         "height": 96})


@pytest.fixture(autouse=True)
def _fake_env_importable(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.syspath_prepend(str(TESTS))


def _fake(**kw):
    return AuditConfig(task="placement", trials=kw.pop("trials", 40), trials_per_scene=kw.pop("per", 8),
                       env_factory=FAKE, **SMALL, **kw)


def test_correct_fast_path_agrees_and_rates_match_the_records():
    result, records = run_audit(_fake(), show_progress=False)
    assert result["trials"] == len(records) == 40 and result["scenes"] == 5
    assert result["agreement"] == 1.0 and result["disagreements"] == []
    assert result["agreement_95"][0] < 1.0 and result["agreement_95"][1] == pytest.approx(1.0)
    assert result["discarded_fast"] > 0                      # the fake discards every 17th point: counted
    labelled = [r["fast"]["label"] for r in records if r["fast"]["label"] is not None]
    assert result["positive_rate"] == pytest.approx(sum(labelled) / len(labelled))
    assert sum(row["trials"] for row in result["scene_categories"].values()) == 40
    assert sum(row["trials"] for row in result["acting_categories"].values()) == 40
    assert {"fast_s", "slow_s", "cpu", "positive_rate_slow", "seed", "split", "task"} <= set(result)


def test_broken_fast_shortcut_is_caught():
    result, records = run_audit(_fake(env_config={"flip_fast_every": 3}), show_progress=False)
    flipped = [r for r in records if r["point_index"] % 3 == 0 and r["slow"]["label"] is not None]
    assert flipped, "the seed must give some trials at a point index divisible by 3"
    assert result["disagreeing"] == len(flipped)
    assert result["agreement"] == pytest.approx(1 - len(flipped) / 40)
    first = result["disagreements"][0]
    assert first["fast"]["reason"] == "broken_shortcut" and first["slow"]["reason"] in ("on_box", "on_ground")
    assert first["fast"]["label"] == (not first["slow"]["label"])
    assert {"scene_seed", "point_index", "point_world", "acting", "yaw", "scale"} <= set(first)


def test_trials_do_not_depend_on_workers():
    one, rec1 = run_audit(_fake(trials=24), show_progress=False)
    two, rec2 = run_audit(_fake(trials=24, workers=2), show_progress=False)
    key = [(r["scene_seed"], r["point_index"], r["acting"]["category"], r["yaw"]) for r in rec1]
    assert key == [(r["scene_seed"], r["point_index"], r["acting"]["category"], r["yaw"]) for r in rec2]
    assert [j.quota for j in plan_jobs(_fake(trials=24, per=10))] == [10, 10, 4]


def test_rerunning_one_job_reproduces_its_trials():
    _, full = run_audit(_fake(trials=24, env_config={"flip_fast_every": 3}), show_progress=False)
    result, again = run_audit(_fake(trials=24, env_config={"flip_fast_every": 3}, only_jobs=[1]),
                              show_progress=False)
    strip = [{k: v for k, v in r.items() if not k.endswith("_s")} for r in full if r["job"] == 1]
    assert [{k: v for k, v in r.items() if not k.endswith("_s")} for r in again] == strip
    assert result["trials"] == 8 and result["only_jobs"] == [1]
    with pytest.raises(ValueError, match="--job"):
        _fake(trials=24, only_jobs=[3]).validate()


def test_bad_settings_are_clear_errors():
    with pytest.raises(ValueError, match="trials"):
        _fake(trials=0).validate()
    with pytest.raises(ValueError, match="use_sleep"):
        _fake(env_config={"use_sleep": True}).validate()
    with pytest.raises(ValueError, match="unknown task"):
        AuditConfig(task="juggling", split="test_cat", trials=2).validate()


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "o2o_core.cli", "audit", *args], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])})


def test_cli_prints_one_json_line_last_and_writes_records(tmp_path):
    r = _cli("--task", "placement", "--split", "test_cat", "--trials", "10", "--seed", "3", "--points", "256",
             "--image-size", "96", "--env-factory", FAKE, "--env-config", '{"flip_fast_every": 2}',
             "--out", str(tmp_path), "--no-progress")
    assert r.returncode == 0, r.stderr             # a low agreement is a measurement, not an error
    lines = r.stdout.strip().splitlines()
    result = json.loads(lines[-1])
    assert result["task"] == "placement" and result["trials"] == 10 and result["agreement"] < 1
    assert lines[0].startswith("audit placement/test_cat seed 3")
    saved = json.loads(Path(result["records_file"]).read_text())
    assert len(saved["records"]) == 10 and saved["result"]["agreement"] == result["agreement"]
    report = subprocess.run([sys.executable, "-m", "sim_datagen.generation.audit_report", str(tmp_path)],
                            capture_output=True, text=True)
    assert report.returncode == 0, report.stderr
    row = next(line for line in report.stdout.splitlines() if line.startswith("| placement | test_cat | 10 |"))
    assert f"{result['agreement']:.3f}" in row and "broken_shortcut" not in row


def test_cli_bad_input_exits_2_with_one_line():
    r = _cli("--task", "placement", "--split", "test_cat", "--trials", "-1")
    assert r.returncode == 2 and r.stdout.strip().count("\n") == 0 and "trials" in r.stdout + r.stderr
    r = _cli("--task", "placement", "--split", "test_cat", "--trials", "3", "--env-config", "[1]")
    assert r.returncode == 2 and "JSON object" in r.stdout + r.stderr
    r = _cli("--task", "placement", "--split", "test_cat", "--trials", "3", "--image-size", "4")
    assert r.returncode == 2 and "--image-size" in r.stdout + r.stderr


def test_audit_and_datagen_take_their_scan_flags_from_one_home():
    """Same defaults as GenerationConfig and the camera; a changed default there changes both."""
    from o2o_core import cli
    from sim_datagen.camera import Camera
    from sim_datagen.commands._args import camera_from_args
    from sim_datagen.generation.plan import GenerationConfig

    parser = cli.build_parser()
    base = ["--task", "placement", "--split", "test_cat", "--trials", "3"]
    audit = parser.parse_args(["audit", *base])
    datagen = parser.parse_args(["datagen", *base, "--out", "x"])
    generation = GenerationConfig(task="placement", split="test_cat", trials=3, out="x")
    camera = Camera()
    for args in (audit, datagen):
        assert (args.points, args.object_points) == (generation.n_points, generation.object_points)
        assert camera_from_args(args, "open3d") == {"backend": "open3d", "distance": camera.distance,
                                                     "width": camera.intrinsics.width,
                                                     "height": camera.intrinsics.height}
    assert AuditConfig(task="placement", split="test_cat", trials=3).n_points == generation.n_points


# ------------------------------------------------------------------ the real environments
#: Few clutter items keep the placement scene (built twice: fast, and rebuilt for the slow path)
#: quick, and one placement trial (its drop test runs the full 12 000 steps without sleeping).
SMOKE_ENV = {"placement": {"max_clutter": 2}}
SMOKE_TRIALS = {"placement": 1}


@pytest.mark.parametrize("task", ["placement", "fitting", "pushing", "stacking"])
def test_real_env_audit_runs_and_reports(task):
    n = SMOKE_TRIALS.get(task, 2)
    cfg = AuditConfig(task=task, split="train_cat_train_shape", trials=n, trials_per_scene=2, seed=1,
                      n_points=1024, object_points=128, camera={"backend": "open3d", "width": 128, "height": 128},
                      env_config=SMOKE_ENV.get(task, {}))
    result, records = run_audit(cfg, show_progress=False)
    assert result["trials"] == len(records) == n and result["scenes"] == 1
    same = [r["fast"]["label"] == r["slow"]["label"] for r in records]
    assert result["agreement"] == pytest.approx(sum(same) / n)
    assert result["slow_config"] == SLOW_CONFIG and result["slow_s"] > 0 and result["fast_s"] > 0
    print(task, json.dumps({k: result[k] for k in ("agreement", "reasons_fast", "reasons_slow")}))


def test_real_env_broken_shortcut_is_caught(monkeypatch):
    """A real env whose fast path (snapshot restore) gets a label-flipping bug."""
    from sim_datagen.envs.base import TaskEnv

    honest = TaskEnv.run_trial

    def broken(self, scene, trial):
        out = honest(self, scene, trial)
        if not self.rebuild_per_trial and out.label is not None:
            out.label = not out.label
        return out

    monkeypatch.setattr(TaskEnv, "run_trial", broken)
    cfg = AuditConfig(task="pushing", split="train_cat_train_shape", trials=2, trials_per_scene=2, seed=1,
                      n_points=1024, object_points=128, camera={"backend": "open3d", "width": 128, "height": 128})
    result, records = run_audit(cfg, show_progress=False)
    labelled = sum(r["slow"]["label"] is not None for r in records)
    assert labelled and result["disagreeing"] >= labelled
