"""The shard function: build scenes, scan each once, run many trials from its snapshot, write a shard.

:func:`run_shard` is what every backend executes (a local process or a Ray task): the same
function on the same :class:`~sim_datagen.generation.plan.ShardTask` gives the same shard.
The environment and camera are created once per worker process and cached; with a
catalogue (``--catalog``) the worker loads it itself from the path and digest in the job's
identity.
"""

from __future__ import annotations

import importlib
import inspect
import json
import time
from collections import Counter

import numpy as np

from o2o_core.data import ShardWriter

from .plan import GENERATOR_VERSION, ShardTask
from .scenes import next_scene

_CACHE: dict[str, tuple] = {}


def make_default_env(task: str, env_config: dict, object_points: int, assets=None):
    """The real task environment (``sim_datagen.envs``) over ``assets``: the run's
    catalogue library, or the procedural :class:`~sim_datagen.assets.AssetLibrary` (None)."""
    from sim_datagen.assets import AssetLibrary
    from sim_datagen.envs import make_env

    assets = assets if assets is not None else AssetLibrary()
    return make_env(task, assets, {**env_config, "object_points": int(object_points)})


def _load_factory(spec: str):
    module, _, name = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot load env factory {spec!r}: {exc}") from None


def env_and_camera(identity: dict):
    """(env, camera) for a plan identity, cached per process.

    An env factory is called as ``factory(task, env_config, object_points)``; when the
    identity has a ``catalog`` (``--catalog``), with ``assets=`` the library this worker
    builds from it (:func:`~.catalog_spec.library_from_spec`), so the factory must take it.
    """
    key = json.dumps(identity, sort_keys=True)
    if key not in _CACHE:
        from sim_datagen.camera import Camera

        factory = _load_factory(identity["env_factory"])
        kwargs = {}
        if identity.get("catalog") is not None:
            if "assets" not in inspect.signature(factory).parameters:
                raise ValueError(f"env factory {identity['env_factory']!r} takes no assets= argument, "
                                 f"so it cannot generate from a catalogue")
            from .catalog_spec import library_from_spec
            kwargs["assets"] = library_from_spec(identity["catalog"])
        env = factory(identity["task"], dict(identity["env_config"]), identity["object_points"], **kwargs)
        _CACHE[key] = (env, Camera(**identity["camera"]))
    return _CACHE[key]


def _count(table: dict, category: str, label: bool) -> None:
    row = table.setdefault(str(category), {"trials": 0, "positives": 0})
    row["trials"] += 1
    row["positives"] += int(bool(label))


def _trial_meta(shard: ShardTask, scene_no: int, trial_no: int, trial, outcome) -> dict:
    acting = trial.acting
    meta = {k: v for k, v in trial.meta.items() if k != "cambase2world"}
    meta.update(outcome.meta)
    meta.update(uid=f"{shard.name}/{scene_no}/{trial_no}", yaw=float(trial.yaw), scale=float(trial.scale),
                object_category=str(acting.category), object_index=int(getattr(acting, "index", -1)),
                object_seed=int(getattr(acting, "seed", 0)), reason=str(outcome.reason),
                point_world=np.asarray(trial.point_world, float).tolist())
    return meta


def run_shard(shard: ShardTask, progress=None) -> dict:
    """Generate ``shard.quota`` labelled trials and write ``shard.path`` atomically.

    ``progress`` (optional) is anything with ``put((labelled, positive))``, called per trial
    (a multiprocessing queue for the local backend).  Returns the shard's summary dict
    (also stored in the shard).  RuntimeError if ``max_scene_attempts`` scenes cannot fill it.
    """
    t_start = time.perf_counter()
    identity = shard.identity
    env, camera = env_and_camera(identity)
    seconds = Counter(setup=time.perf_counter() - t_start)   # env + camera creation (once per process)
    rng = np.random.default_rng(shard.seed)
    config = {**identity, "shard": {"index": shard.index, "name": shard.name, "seed": shard.seed,
                                    "quota": shard.quota}}
    writer = ShardWriter(shard.path, identity["task"], identity["split"], shard.name, GENERATOR_VERSION, config)
    discards, scene_discards = Counter(), Counter()
    scene_cats: dict = {}
    object_cats: dict = {}
    positives = attempts = scenes = steps = 0
    while writer.num_trials < shard.quota:
        attempts += 1
        if attempts > identity["max_scene_attempts"]:
            raise RuntimeError(f"shard {shard.name}: {identity['max_scene_attempts']} scene attempts gave "
                               f"{writer.num_trials} of {shard.quota} trials (scene discards "
                               f"{dict(scene_discards)}, trial discards {dict(discards)})")
        count = min(identity["trials_per_scene"], shard.quota - writer.num_trials)
        built = next_scene(env, camera, identity, rng, count, seconds, scene_discards)
        if built is None:
            continue
        scene, scan, applicable, possible, trials = (built.scene, built.scan, built.applicable,
                                                     built.possible, built.trials)
        scene_no, scenes, scan_row = scenes, scenes + 1, None
        category = str(scene.meta.get("scene_category", "unknown"))
        for trial_no, trial in enumerate(trials):
            t0 = time.perf_counter()
            outcome = env.run_trial(scene, trial)
            seconds["simulate"] += time.perf_counter() - t0
            steps += int(outcome.timings.get("steps", 0))
            if outcome.label is None:
                discards[outcome.reason] += 1
                continue
            if scan_row is None:
                scan_meta = {**scene.meta, **scan.meta, "cambase2world": scan.cambase2world.tolist(),
                             "scene_seed_in_shard": scene.seed, "scene_no": scene_no}
                scan_row = writer.add_scan(scan.xyz, scan.normals, applicable, possible, category, scan_meta)
            label = bool(outcome.label)
            writer.add_trial(scan_row, trial.point_index, trial.object_xyz, label, trial.acting.category,
                             _trial_meta(shard, scene_no, trial_no, trial, outcome))
            positives += int(label)
            _count(scene_cats, category, label)
            _count(object_cats, trial.acting.category, label)
            if progress is not None:
                progress.put((1, int(label)))
    seconds["total"] = time.perf_counter() - t_start
    summary = {"trials": writer.num_trials, "positives": positives, "negatives": writer.num_trials - positives,
               "scans": writer.num_scans, "scenes": scenes, "scene_attempts": attempts, "steps": steps,
               "discards": dict(discards), "scene_discards": dict(scene_discards),
               "scene_categories": scene_cats, "object_categories": object_cats, "seconds": dict(seconds)}
    writer.summary = summary
    writer.commit()
    return summary
