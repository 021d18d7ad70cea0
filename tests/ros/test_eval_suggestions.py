"""``o2o eval-suggestions`` with the real placement environment: a suggestion is simulated as
the very trial datagen labels at that point and yaw, the yaw is part of the start pose, and an
interrupted run resumes to the same JSON."""

from __future__ import annotations

import json
from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.slow
SPLIT = "train_cat_train_shape"


def _tiny_generation(tmp_path):
    from sim_datagen.generation import GenerationConfig

    return GenerationConfig(task="placement", split=SPLIT, trials=4, out=str(tmp_path / "data"), workers=1,
                            trials_per_shard=4, trials_per_scene=4, n_points=1024, object_points=128,
                            camera={"backend": "open3d", "width": 224, "height": 224}, seed=3)


def test_a_suggestion_is_simulated_as_the_trial_datagen_labels(tmp_path):
    """Generate a tiny shard, rebuild its first scene the way the shard worker does, and put
    each of its trials to the command's simulator as a suggestion: the held object at another
    yaw, the suggestion's yaw making up the difference.  Label and reason equal the shard's."""
    from o2o_afford_ros.tools.suggestion_eval import _Simulator
    from o2o_core.data import TrialDataset
    from sim_datagen.generation import generate
    from sim_datagen.generation.plan import plan_shards
    from sim_datagen.generation.scenes import next_scene
    from sim_datagen.generation.shard_worker import env_and_camera
    from sim_datagen.generation.suggestion_trials import HeldScene, suggestion_trial

    cfg = _tiny_generation(tmp_path)
    generate(cfg, show_progress=False)
    ds = TrialDataset(cfg.split_dir)
    stored = {}
    for i in range(len(ds)):
        meta = ds.trial_meta(i)
        _, scene_no, trial_no = meta["uid"].split("/")
        if scene_no == "0":
            stored[int(trial_no)] = (bool(ds.labels[i]), meta["reason"], int(ds[i]["point_index"]), meta["yaw"])
    assert stored, "the first scene gave no labelled trial"

    shard = plan_shards(cfg, cfg.trials, 1)[0]
    env, camera = env_and_camera(shard.identity)
    rng = np.random.default_rng(shard.seed)
    built = None
    while built is None:                       # as run_shard: discarded scenes are skipped
        built = next_scene(env, camera, shard.identity, rng, 4, Counter(), Counter())
    for trial_no, trial in enumerate(built.trials):     # back to back, as in the shard
        delta = 0.7 + 0.3 * trial_no
        held = SimpleNamespace(acting=trial.acting, yaw=trial.yaw - delta, scale=trial.scale)
        sim = _Simulator(env, HeldScene(built, held, 1, {}, {}), "placement")
        got = sim.run(trial.point_index, delta)
        mapped = suggestion_trial(env, built, held, trial.point_index, delta)
        assert mapped.acting is trial.acting and mapped.scale == trial.scale
        assert mapped.yaw == pytest.approx(trial.yaw, abs=1e-12)
        np.testing.assert_array_equal(mapped.point_world, trial.point_world)
        assert mapped.meta["cambase2world"] == trial.meta["cambase2world"]
        if trial_no in stored:
            label, reason, point_index, yaw = stored[trial_no]
            assert point_index == trial.point_index and yaw == pytest.approx(trial.yaw, abs=1e-9)
            assert (got["label"], got["reason"]) == (label, reason), (trial_no, got, stored[trial_no])
    assert len(stored) >= 2


@pytest.fixture(scope="module")
def edge_table(lib):
    from sim_datagen.envs import make_env

    env = make_env("placement", lib)
    scene = env.build_scene(np.random.default_rng(0), SPLIT, heavy=lib.get("table", 0), clutter=[])
    return env, scene


def _one_point_scan(point_world, azimuth: float):
    """A scan of one point whose cambase is turned by ``azimuth`` about z (camera heading)."""
    c, s = np.cos(azimuth), np.sin(azimuth)
    c2w = np.eye(4)
    c2w[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    c2w[:3, 3] = [0.3, -2.0, 0.9]
    xyz = (np.asarray([point_world], float) - c2w[:3, 3]) @ c2w[:3, :3]
    return SimpleNamespace(xyz=xyz.astype(np.float64), cambase2world=c2w)


def test_the_suggested_yaw_decides_the_outcome_at_a_table_edge(lib, edge_table):
    """A kettle's centre of mass sits 3.7 cm behind its box centre: at the table's edge it tips
    when its back faces out (world yaw pi) and stands facing in (yaw 0).  Held at yaw pi, the
    suggestion 'turn by pi' must stand; ignoring the yaw tips it.  Held at pi/2, 'turn by
    -pi/2' must stand; the wrong sign (pi/2 + pi/2 = pi) tips it."""
    from o2o_afford_ros.tools.suggestion_eval import _Simulator
    from sim_datagen.generation.suggestion_trials import HeldScene, suggestion_trial

    env, scene = edge_table
    top = scene.extras["top_z"]
    hx = lib.get("table", 0).size[0] / 2
    kettle = lib.get("kettle", 0)
    scan = _one_point_scan([hx - 0.01, -0.6, top], azimuth=0.9)
    built = SimpleNamespace(scene=scene, scan=scan)

    def outcome(held_yaw, yaw):
        held = SimpleNamespace(acting=kettle, yaw=held_yaw, scale=1.0)
        return _Simulator(env, HeldScene(built, held, 1, {}, {}), "placement").run(0, yaw)

    turned = outcome(np.pi, np.pi)
    assert turned["label"] is True, turned
    ignored = outcome(np.pi, 0.0)                     # what a mapping that drops the yaw simulates
    assert ignored["label"] is False and ignored["reason"].startswith("phase1_"), ignored
    assert outcome(np.pi / 2, -np.pi / 2)["label"] is True
    wrong_sign = env.run_trial(scene, suggestion_trial(env, built, SimpleNamespace(
        acting=kettle, yaw=np.pi / 2 + np.pi / 2, scale=1.0), 0, 0.0))
    assert wrong_sign.label is False

    # the trial's cloud is the held cloud turned by the suggested yaw (cambase, about +z)
    from o2o_core.geometry.boxes import box_centred
    from o2o_core.inference.yaw import rotate_about_z

    mug = lib.get("mug", 0)
    held_trial = env.make_trial(scene, [0.0, 0.0, top], mug, 0.4, 1.0, scan.cambase2world,
                                rng=np.random.default_rng(0))
    held = SimpleNamespace(acting=mug, yaw=0.4, scale=1.0)
    trial = suggestion_trial(env, built, held, 0, 1.1)
    want = box_centred(rotate_about_z(torch.from_numpy(held_trial.object_xyz), torch.tensor([1.1]))[0].numpy())
    wrong = box_centred(rotate_about_z(torch.from_numpy(held_trial.object_xyz), torch.tensor([-1.1]))[0].numpy())

    def chamfer(a, b):
        d = np.linalg.norm(a[:, None] - b[None], axis=-1)
        return float(d.min(1).mean() + d.min(0).mean())

    assert chamfer(trial.object_xyz, want) < 0.5 * chamfer(trial.object_xyz, wrong)
    assert trial.yaw == pytest.approx(0.4 + 1.1)


def _eval_config(records, scenes=3):
    from o2o_afford_ros.tools.suggestion_eval import SuggestionEvalConfig

    return SuggestionEvalConfig(tasks=["placement"], splits=["train_cat_test_shape"], scenes=scenes,
                                records=str(records), seed=5, top_k=2, oracle_draws=3, n_points=1024,
                                object_points=128, camera={"backend": "open3d", "width": 224, "height": 224})


def test_resume_after_an_interrupt_gives_the_same_json(tmp_path, monkeypatch):
    from o2o_afford_ros.tools import suggestion_eval

    whole, whole_records = suggestion_eval.run(_eval_config(tmp_path / "a"), show_progress=False)
    block = whole["results"]["placement"]["train_cat_test_shape"]
    assert block["scenes"] == 3 and set(block["methods"]) == {"ours", "random", "heuristic"}
    assert all(len(r["random"]) == 3 and len(r["methods"]["ours"]["suggestions"]) <= 2 for r in whole_records)

    real, calls = suggestion_eval.run_scene_job, []

    def interrupted(job, progress=None):
        calls.append(job.index)
        if len(calls) == 2:
            raise KeyboardInterrupt          # the run is stopped during its second scene
        return real(job, progress)

    monkeypatch.setattr(suggestion_eval, "run_scene_job", interrupted)
    with pytest.raises(KeyboardInterrupt):
        suggestion_eval.run(_eval_config(tmp_path / "b"), show_progress=False)
    monkeypatch.setattr(suggestion_eval, "run_scene_job", real)
    path = tmp_path / "b" / suggestion_eval.RECORDS_NAME
    assert len(path.read_text().splitlines()) == 1
    with open(path, "a") as fh:                     # a write torn by a kill
        fh.write('{"task": "placement", "split": "train_cat_')
    resumed, resumed_records = suggestion_eval.run(_eval_config(tmp_path / "b"), show_progress=False)
    assert resumed["run"]["scenes_run"] == 2
    strip = lambda s: json.dumps({k: v for k, v in s.items() if k != "run"}, sort_keys=True)
    assert strip(resumed) == strip(whole)
    key = lambda r: {k: v for k, v in r.items() if k != "seconds"}
    assert [key(r) for r in resumed_records] == [key(r) for r in whole_records]
    # other settings are refused, more scenes extend the same folder
    with pytest.raises(ValueError, match="other settings"):
        cfg = _eval_config(tmp_path / "b")
        cfg.top_k = 3
        suggestion_eval.run(cfg, show_progress=False)
