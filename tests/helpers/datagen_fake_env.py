"""TEST DOUBLE for the generation driver: a tiny fake task environment (no physics).

Scene: a ground square plus one box whose height is drawn per scene.  A trial at a scan
point is labelled by a rule that is easy to check from the stored data alone:
success iff the point lies on the box top (world z > 0.05).  Every 17th point index is
"discarded" (label None), and 10% of scenes "never settle", so discard counting is exercised.
It follows the TaskEnv interface (sim_datagen/envs/base.py) only as far as the driver uses it.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import trimesh

from o2o_core.tasks import task_masks

CATEGORIES = ("fake_mug", "fake_box", "fake_bowl")


@dataclass
class FakeDiscard:
    reason: str

    def __bool__(self):
        return False


@dataclass
class FakeScene:
    seed: int
    height: float
    center: np.ndarray
    meta: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    def meshes(self):
        ground = trimesh.creation.box((3.0, 3.0, 0.02)).apply_translation((0, 0, -0.01))
        box = trimesh.creation.box((0.8, 0.8, self.height)).apply_translation((0, 0, self.height / 2))
        return [(ground, 0), (box, 1)]

    def __bool__(self):
        return True


class FakeEnv:
    task = "placement"

    def __init__(self, delay: float = 0.0, pid_dir: str | None = None, object_points: int = 32):
        self.delay, self.object_points, self.rebuild_per_trial = float(delay), int(object_points), False
        if pid_dir:                      # lets a test find (and kill) the worker processes
            os.makedirs(pid_dir, exist_ok=True)
            open(os.path.join(pid_dir, str(os.getpid())), "w").close()

    def build_scene(self, rng, split):
        seed = int(rng.integers(2**31 - 1))
        r = np.random.default_rng(seed)
        if r.random() < 0.1:
            return FakeDiscard("fake_never_settled")
        height = float(r.uniform(0.1, 0.4))
        return FakeScene(seed, height, np.array([0.0, 0.0, height / 2]),
                         meta={"scene_category": "fake_table", "scene_index": seed % 7},
                         timings={"build": 0.001, "settle": 0.002})

    def masks(self, scene, scan):
        return task_masks("placement", scan.xyz, scan.normals)

    def sample_trials(self, scene, scan, applicable, possible, rng, count, split):
        candidates = np.nonzero(possible)[0]
        world = scan.to_world(scan.xyz)
        out = []
        for idx in rng.choice(candidates, size=count):
            k = int(rng.integers(len(CATEGORIES)))
            cloud = (rng.random((self.object_points, 3)) - 0.5).astype(np.float32) * 0.1
            out.append(SimpleNamespace(point_index=int(idx), point_world=world[idx],
                                       acting=SimpleNamespace(category=CATEGORIES[k], index=k, seed=0),
                                       yaw=float(rng.uniform(0, 6.28)), scale=1.0, object_xyz=cloud, meta={}))
        return out

    def run_trial(self, scene, trial):
        if self.delay:
            time.sleep(self.delay)
        timings = {"trial": self.delay, "steps": 10}
        if trial.point_index % 17 == 0:
            return SimpleNamespace(label=None, reason="fake_unstable", meta={}, timings=timings)
        ok = bool(trial.point_world[2] > 0.05)
        return SimpleNamespace(label=ok, reason="on_box" if ok else "on_ground", meta={"fake": True},
                               timings=timings)


def make_fake_env(task: str, env_config: dict, object_points: int) -> FakeEnv:
    """Env factory with the signature the generation driver expects."""
    return FakeEnv(object_points=object_points, **env_config)


class AuditFakeEnv(FakeEnv):
    """The fake env as ``o2o audit`` drives it: takes the audit's path options, and with
    ``flip_fast_every=k`` a deliberately broken fast-path shortcut flips the label of every
    labelled trial whose point index is a multiple of k (the slow path stays correct)."""

    def __init__(self, rebuild_per_trial=False, reference_mode=False, use_sleep=True, flip_fast_every=0,
                 **kwargs):
        super().__init__(**kwargs)
        self.rebuild_per_trial, self.reference_mode = bool(rebuild_per_trial), bool(reference_mode)
        self.use_sleep, self.flip_fast_every = bool(use_sleep), int(flip_fast_every)

    def run_trial(self, scene, trial):
        out = super().run_trial(scene, trial)
        fast = not (self.rebuild_per_trial or self.reference_mode)
        if fast and self.flip_fast_every and out.label is not None and trial.point_index % self.flip_fast_every == 0:
            out.label, out.reason = (not out.label), "broken_shortcut"
        return out


def make_audit_fake_env(task: str, env_config: dict, object_points: int) -> AuditFakeEnv:
    """Env factory for the audit tests (same signature as the generator's)."""
    return AuditFakeEnv(object_points=object_points, **env_config)
