"""Closed-loop evaluation, simulator side: fresh scenes, the object held, and the trial a
suggested start pose stands for.

``o2o eval-suggestions`` (o2o_afford_ros/suggestion_eval.py) asks the node's pipeline for
start poses on a scan and simulates each of them here, with the generator's own functions:

- :func:`eval_scene_seed` (the seed rule): scene ``j`` of (seed, task, split) draws its random
  stream from ``SeedSequence([seed, crc32(task), crc32(split), j, crc32(b"o2o-eval-suggestions")])``.
  Shards (:func:`~.plan.shard_seed`: the first four words only) and the audit (last word
  ``crc32(b"o2o-audit")``) use other sequences, so no evaluation scene is a scene of a
  training, validation or test shard, whatever their seeds (the asset pool of the split is
  the same: ``train_cat_test_shape`` scenes use the validation split's shapes).
- :func:`held_scene`: the generator's scene step (:func:`~.scenes.next_scene`) with one
  sampled trial.  That trial is the **held object**: its acting asset, yaw (about world z),
  scale and cloud (cambase, box-centred; what the node receives as ``object_cloud``).
- :func:`suggestion_trial`: a suggestion (scan point index, yaw relative to the cloud as
  given) -> the :class:`~sim_datagen.envs.TrialSpec` datagen would run at that point with
  the held object turned by that yaw: ``env.make_trial(scene, world[i], asset,
  held.yaw + yaw, held.scale, cambase2world, point_index=i)``.  Cambase and world share
  the z axis, so turning the cambase cloud by ``yaw`` about +z (``o2o_core.inference.yaw``)
  is turning the object by ``yaw`` about world z: the world yaw adds.  Stacking's acting
  object keeps its settled orientation (``env.trial_at_point``), so only yaw 0 maps there.
- :func:`random_applicable`: uniformly random applicable scan points (the random baseline
  and the oracle estimate), drawn from a stream of their own.
"""

from __future__ import annotations

import zlib
from collections import Counter
from dataclasses import dataclass

import numpy as np

from .scenes import SceneTrials, next_scene

#: The last word of every evaluation scene's seed sequence (see the module docstring).
EVAL_SEED_TAG = zlib.crc32(b"o2o-eval-suggestions")


def eval_scene_seed(seed: int, task: str, split: str, index: int) -> int:
    """Seed of evaluation scene ``index``: a pure function of (seed, task, split, index)."""
    words = [int(seed) & 0xFFFFFFFF, zlib.crc32(task.encode()), zlib.crc32(split.encode()), int(index),
             EVAL_SEED_TAG]
    return int(np.random.SeedSequence(words).generate_state(1, dtype=np.uint64)[0] >> 1)


@dataclass
class HeldScene:
    """A built, scanned scene and the acting object held for it.

    Attributes:
        built: the generator's :class:`~.scenes.SceneTrials` (scene, scan, masks, one trial).
        held: that trial (``acting``, ``yaw`` about world z, ``scale``, ``object_xyz`` [m, 3]
            cambase, box-centred: the object cloud the pipeline gets).
        attempts: scene builds tried (discarded ones included).
        discards: reasons of the discarded attempts.
        seconds: the scene step's timings (build_call, build, settle, scan, sample).
    """

    built: SceneTrials
    held: object
    attempts: int
    discards: dict
    seconds: dict


def held_scene(env, camera, identity: dict, rng, max_attempts: int = 200) -> HeldScene:
    """Build scenes from ``rng`` until one is usable (:func:`~.scenes.next_scene` with one trial).

    ``identity`` is a plan identity (``split``, ``n_points``).  RuntimeError after
    ``max_attempts`` discarded builds.
    """
    seconds, discards = Counter(), Counter()
    for attempt in range(1, int(max_attempts) + 1):
        built = next_scene(env, camera, identity, rng, 1, seconds, discards)
        if built is not None:
            return HeldScene(built, built.trials[0], attempt, dict(discards), dict(seconds))
    raise RuntimeError(f"{max_attempts} scene attempts gave no usable scene (discards {dict(discards)})")


def suggestion_trial(env, built: SceneTrials, held, point_index: int, yaw: float = 0.0):
    """The trial datagen runs for a start pose at scan point ``point_index`` with the held
    object turned by ``yaw`` (radians about +z, relative to ``held.object_xyz``).

    ValueError for a point outside the scan, and for a non-zero yaw on an env whose acting
    object keeps a fixed orientation (stacking).
    """
    from sim_datagen.envs.base import scan_points_world

    scan = built.scan
    n = len(scan.xyz)
    index = int(point_index)
    if not 0 <= index < n:
        raise ValueError(f"point index {index} is outside the scan's {n} points")
    world = scan_points_world(scan)[index]
    c2w = np.asarray(scan.cambase2world, dtype=np.float64)
    rng = np.random.default_rng(index)      # only samples the trial's cloud; the physics ignores it
    if hasattr(env, "trial_at_point"):       # stacking: the settled orientation, box centre over p
        if abs(float(yaw)) > 1e-9:
            raise ValueError(f"the {env.task} trial keeps the acting object's settled orientation; "
                             f"a suggestion with yaw {float(yaw):.3f} rad has no trial (use yaw_samples 1)")
        return env.trial_at_point(built.scene, world, c2w, point_index=index, rng=rng)
    return env.make_trial(built.scene, world, held.acting, float(held.yaw) + float(yaw), float(held.scale), c2w,
                          point_index=index, rng=rng)


def random_applicable(applicable: np.ndarray, count: int, rng) -> np.ndarray:
    """``count`` distinct indices drawn uniformly from the True rows of ``applicable`` [n]
    (all of them, shuffled, when there are fewer); int64 [<= count]."""
    candidates = np.flatnonzero(np.asarray(applicable, dtype=bool))
    if len(candidates) == 0:
        return np.zeros(0, dtype=np.int64)
    size = min(int(count), len(candidates))
    return np.asarray(rng.choice(candidates, size=size, replace=False), dtype=np.int64)
