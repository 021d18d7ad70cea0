"""Generation driver: plan, local processes, resume after kill -9, Ray = local (fake env test double)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from o2o_core.data import TrialDataset, read_manifest
from sim_datagen.generation import GenerationConfig, generate, plan_shards, shard_seed
from sim_datagen.generation.plan import shard_quotas

TESTS = Path(__file__).resolve().parents[1]
FAKE = "helpers.datagen_fake_env:make_fake_env"
SMALL = dict(task="placement", split="test_cat", trials_per_shard=20, trials_per_scene=8, n_points=256,
             object_points=32, camera={"backend": "open3d", "width": 96, "height": 96}, env_factory=FAKE)


@pytest.fixture(autouse=True)
def _fake_env_importable(monkeypatch):
    """Spawned workers and Ray workers import the test double through PYTHONPATH."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.syspath_prepend(str(TESTS))


def _contents(split_dir) -> dict:
    """{shard name: arrays that define its trials}, for comparing runs."""
    out = {}
    for path in sorted(Path(split_dir).glob("shard-*.h5")):
        with h5py.File(path) as h5:
            uids = [json.loads(m)["uid"] for m in h5["trials/meta"][()]]
            out[path.name] = dict(label=h5["trials/label"][()], point_index=h5["trials/point_index"][()],
                                  scan=h5["trials/scan"][()], obj=h5["trials/object_xyz"][()],
                                  xyz=h5["scans/xyz"][()], uids=uids)
    return out


def _assert_same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for name in a:
        for key in a[name]:
            np.testing.assert_array_equal(a[name][key], b[name][key], err_msg=f"{name}:{key}")


def test_plan_seeds_are_pure_and_quotas_cover_trials(tmp_path):
    assert shard_seed(0, "placement", "test_cat", 3) == shard_seed(0, "placement", "test_cat", 3)
    seeds = {shard_seed(s, t, sp, i) for s in (0, 1) for t in ("placement", "pushing")
             for sp in ("test_cat", "train_cat_test_shape") for i in range(5)}
    assert len(seeds) == 40
    assert shard_quotas(45, 20) == [20, 20, 5] and shard_quotas(40, 20) == [20, 20]
    cfg = GenerationConfig(trials=45, out=str(tmp_path), **SMALL)
    tasks = plan_shards(cfg, 45, name_workers=2)
    assert [t.name for t in tasks] == ["shard-0000-00000.h5", "shard-0001-00000.h5", "shard-0000-00001.h5"]
    assert [t.seed for t in plan_shards(cfg, 100, 2)[:3]] == [t.seed for t in tasks]   # growing keeps seeds


def test_local_generation_manifest_matches_shards_and_resume_keeps_them(tmp_path):
    cfg = GenerationConfig(trials=50, out=str(tmp_path), workers=2, **SMALL)
    manifest = generate(cfg, show_progress=False)
    split = tmp_path / "placement" / "test_cat"
    ds = TrialDataset(split)
    assert len(ds) == manifest["trials"] == 50 and manifest["num_shards"] == 3
    assert manifest["positives"] == int(ds.labels.sum()) and 0 < manifest["positives"] < 50
    assert manifest["discards"]["fake_unstable"] > 0 and manifest["scene_discards"]["fake_never_settled"] > 0
    assert sum(v["trials"] for v in manifest["object_categories"].values()) == 50
    assert set(manifest["cost_per_trial_s"]) >= {"build", "settle", "scan", "simulate", "total"}
    assert manifest["runs"][-1]["trials_per_s"] > 0
    # labels follow the fake rule: success iff the point is on the box top (world z > 0.05)
    for i in range(len(ds)):
        sample = ds[i]
        c2w = np.asarray(ds.read_scan(*sample["scan_key"])["meta"]["cambase2world"])
        z_world = (c2w[:3, :3] @ sample["point"] + c2w[:3, 3])[2]
        assert sample["label"] == float(z_world > 0.05)
        assert sample["possible"][sample["point_index"]]
    uids = [ds.trial_meta(i)["uid"] for i in range(len(ds))]
    assert len(set(uids)) == len(uids)
    from sim_datagen.generation.report import HEADER, manifest_row
    row = manifest_row(read_manifest(split))
    assert row.startswith("| placement | test_cat | 50 |") and row.count("|") == HEADER.splitlines()[0].count("|")
    before = _contents(split)
    again = generate(GenerationConfig(trials=50, out=str(tmp_path), workers=1, **SMALL), show_progress=False)
    assert again["runs"][-1]["shards_written"] == 0 and again["runs"][-1]["shards_kept"] == 3
    assert len(again["runs"]) == 2
    _assert_same(before, _contents(split))
    with pytest.raises(ValueError, match="other settings.*trials_per_scene"):
        generate(GenerationConfig(trials=50, out=str(tmp_path), **{**SMALL, "trials_per_scene": 4}),
                 show_progress=False)


def test_target_positives_adds_shards_until_reached(tmp_path, monkeypatch):
    import sim_datagen.generation.driver as driver

    waves, real = [], driver.run_local

    def watching(todo, workers, on_done, on_progress):   # the manifest names each wave's end as it starts
        waves.append(read_manifest(tmp_path / "placement" / "test_cat")["runs"][-1]["wave_trials"])
        return real(todo, workers, on_done, on_progress)

    monkeypatch.setattr(driver, "run_local", watching)
    cfg = GenerationConfig(trials=20, out=str(tmp_path), target_positives=12, **SMALL)
    manifest = generate(cfg, show_progress=False)
    assert manifest["positives"] >= 12 and manifest["trials"] > 20 and manifest["trials"] % 20 == 0
    assert len(TrialDataset(cfg.split_dir)) == manifest["trials"]
    assert manifest["complete"] is True and read_manifest(cfg.split_dir)["complete"] is True
    assert len(waves) >= 2 and waves[0] == 20 and waves == sorted(waves) and waves[-1] == manifest["trials"]
    assert manifest["runs"][-1]["wave_trials"] == manifest["trials"]
    assert manifest["runs"][-1]["max_trials"] == 20 * 20         # the default cap: 20 first waves


def test_the_manifest_says_incomplete_while_shards_are_still_coming(tmp_path, monkeypatch):
    """Positives can pass the target before the wave's last shard: a reader of the manifest
    (the results pipeline) must not take the split as finished until generate() returns."""
    import sim_datagen.generation.driver as driver

    seen, real = [], driver.run_local

    def watching(todo, workers, on_done, on_progress):
        seen.append(read_manifest(tmp_path / "placement" / "test_cat")["complete"])     # before any shard
        def on_done_and_look(task, summary):
            on_done(task, summary)
            seen.append(read_manifest(tmp_path / "placement" / "test_cat")["complete"])
        return real(todo, workers, on_done_and_look, on_progress)

    monkeypatch.setattr(driver, "run_local", watching)
    manifest = generate(GenerationConfig(trials=60, out=str(tmp_path), workers=1, **SMALL), show_progress=False)
    assert seen == [False, False, False, False] and manifest["complete"] is True and manifest["runs"][-1]["complete"]

    def dying(todo, workers, on_done, on_progress):       # one more shard, then the worker dies
        real(todo[:1], workers, on_done, on_progress)
        raise RuntimeError("worker died")

    monkeypatch.setattr(driver, "run_local", dying)
    with pytest.raises(RuntimeError, match="worker died"):
        generate(GenerationConfig(trials=100, out=str(tmp_path), workers=1, **SMALL), show_progress=False)
    interrupted = read_manifest(tmp_path / "placement" / "test_cat")
    assert interrupted["complete"] is False and interrupted["trials"] == 80


def test_bad_arguments_exit_2_with_one_line(tmp_path):
    for extra, message in ((["--task", "juggling"], "unknown task"), (["--workers", "0"], "--workers"),
                           (["--backend", "spark"], "unknown backend")):
        args = ["--task", "placement", "--split", "test_cat", "--trials", "5", "--out", str(tmp_path)] + extra
        proc = subprocess.run([sys.executable, "-m", "o2o_core.cli", "datagen", *args], capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def _datagen_cmd(out, pid_dir):
    env_config = {"delay": 0.03, "pid_dir": str(pid_dir)}     # part of the plan: the same for every run
    return [sys.executable, "-m", "o2o_core.cli", "datagen", "--task", "placement", "--split", "test_cat",
            "--trials", "120", "--trials-per-shard", "20", "--trials-per-scene", "8", "--points", "256",
            "--object-points", "32", "--image-size", "96", "--workers", "2", "--out", str(out), "--env-factory", FAKE,
            "--env-config", json.dumps(env_config), "--no-progress"]


@pytest.mark.slow
def test_killed_worker_resumes_without_loss_or_duplicates(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    reference = subprocess.run(_datagen_cmd(tmp_path / "ref", tmp_path / "ref_pids"), env=env, capture_output=True,
                               text=True, timeout=300)
    assert reference.returncode == 0, reference.stderr
    out, pids = tmp_path / "run", tmp_path / "pids"
    proc = subprocess.Popen(_datagen_cmd(out, pids), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    split = out / "placement" / "test_cat"
    deadline = time.time() + 240
    while time.time() < deadline and not (list(split.glob("shard-*.h5")) and len(os.listdir(pids)) >= 2
                                          if pids.exists() else False):
        time.sleep(0.1)
    finished_before = {p.name for p in split.glob("shard-*.h5")}
    assert finished_before, "no shard finished before the deadline"
    victim = int(sorted(os.listdir(pids))[0])
    os.kill(victim, signal.SIGKILL)                      # a worker we started (the test double wrote its pid)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, (stdout, stderr)
    assert "worker process died" in stdout + stderr
    kept = {p.name for p in split.glob("shard-*.h5")}
    assert finished_before <= kept and len(kept) < 6
    resumed = subprocess.run(_datagen_cmd(out, pids), env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert not list(split.glob("*.partial"))
    manifest = read_manifest(split)
    assert manifest["runs"][-1]["shards_kept"] == len(kept) and manifest["trials"] == 120
    assert manifest["complete"] is True and manifest["runs"][-2]["complete"] is False   # the killed run
    _assert_same(_contents(tmp_path / "ref" / "placement" / "test_cat"), _contents(split))


@pytest.mark.ray
def test_ray_backend_writes_the_same_shards_as_local(tmp_path):
    if os.environ.get("O2O_IN_NETNS") != "1":
        pytest.skip("Ray may only start inside a private network namespace (docs/architecture.md); "
                    "run through tools/hermetic.sh, which sets O2O_IN_NETNS=1")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    local = generate(GenerationConfig(trials=40, out=str(tmp_path / "local"), workers=2, **SMALL), show_progress=False)
    ray_m = generate(GenerationConfig(trials=40, out=str(tmp_path / "ray"), workers=2, **SMALL), backend="ray",
                     show_progress=False)
    assert ray_m["trials"] == local["trials"] == 40 and ray_m["runs"][-1]["backend"] == "ray"
    _assert_same(_contents(tmp_path / "local" / "placement" / "test_cat"),
                 _contents(tmp_path / "ray" / "placement" / "test_cat"))
