"""Task-environment interface: scenes, trials, outcomes, and the shared base.

Frames: SAPIEN world (z up, metres) inside the simulator; **cambase** (docs/architecture.md) for
everything handed to the dataset: the scan's points and the acting object's cloud.  The
scan carries ``cambase2world`` [4, 4]; cambase and world share the z axis.

Life cycle (amortised generation)::

    env = make_env("placement", AssetLibrary())
    scene = env.build_scene(rng, split)          # SceneInstance, or Discard(reason)
    scan = camera.scan(scene.meshes(), pose, ...)
    app, pos = env.masks(scene, scan)
    for trial in env.sample_trials(scene, scan, app, pos, rng, count, split):
        outcome = env.run_trial(scene, trial)     # restores the scene snapshot itself

A scene is built and settled once; its whole physics state is packed
(``physx_system.pack()``) and every trial starts from that snapshot.  With
``rebuild_per_trial`` the scene is rebuilt from its seed for every trial instead, which
gives the same labels and measures what the snapshot saves.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from o2o_core.tasks import get_task, task_masks

#: Labels of scene meshes (and so of scan points); independent of the task.
LABEL_GROUND, LABEL_HEAVY, LABEL_PART, LABEL_CLUTTER, LABEL_ITEM = 0, 1, 2, 3, 4


@dataclass
class Discard:
    """A scene or trial that cannot be labelled (never settled, nothing possible, ...)."""

    reason: str

    def __bool__(self) -> bool:  # lets callers write ``if not scene: ...``
        return False


@dataclass
class SceneInstance:
    """A built, settled scene with its physics snapshot.

    Attributes:
        scene: the ``sapien.Scene``.
        bodies: list of (entity or articulation, label, name) that make up the scan.
        center: [3] world point the camera looks at.
        state: ``physx_system.pack()`` bytes taken after settling (trial start state).
        seed: the scene's own seed; rebuilding with it gives the same scene.
        split: data split the scene's assets come from.
        meta: JSON-able description (scene category/index, clutter, joint positions).
        timings: seconds spent building and settling, ``{'build': s, 'settle': s}``.
        extras: task-specific handles (articulation, scene object, ...).
    """

    scene: object
    bodies: list
    center: np.ndarray
    state: bytes
    seed: int
    split: str
    meta: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    extras: dict = field(default_factory=dict)

    def meshes(self):
        """[(trimesh in world frame, label int)] of everything the camera can see."""
        from sim_datagen.physics import entity_world_meshes

        out = []
        link_labels = self.extras.get("link_labels", {})
        for body, label, _name in self.bodies:
            if isinstance(body, tuple):  # (mesh,): a fixed mesh, e.g. the visible ground's square
                out.append((body[0], label))
                continue
            articulated = hasattr(body, "links")
            for mesh, link_name in entity_world_meshes(body):
                out.append((mesh, link_labels.get(link_name, label) if articulated else label))
        return out

    def __post_init__(self):
        # bodies asleep at the snapshot (it is taken right before construction); unpack()
        # wakes everything, and a woken settled scene costs ~100x more per step until it
        # falls asleep again, so restore() puts these back to sleep
        system = self.scene.physx_system
        self._sleepers = [c for c in system.rigid_dynamic_components if not c.kinematic and c.is_sleeping]
        self._sleepers += [l for l in system.articulation_link_components if l.sleeping]

    def restore(self) -> None:
        """Put the physics back to the snapshot taken after settling (sleeping bodies asleep)."""
        self.scene.physx_system.unpack(self.state)
        for body in self._sleepers:
            body.put_to_sleep()
        for hook in self.extras.get("restore_hooks", ()):
            hook()

    def __bool__(self) -> bool:
        return True


@dataclass
class TrialSpec:
    """One interaction to simulate.

    Attributes:
        point_index: index of the interaction point into the scan's points.
        point_world: [3] the interaction point p in world coordinates.
        acting: the acting object's :class:`~sim_datagen.assets.Asset`.
        yaw: rotation of the acting object about world z (radians) from its object frame.
        scale: uniform scale of the acting object.
        object_xyz: [m, 3] float32, the acting object's complete cloud in cambase,
            oriented as held (yaw, scale applied), centred on its axis-aligned box.
        meta: JSON-able extras (yaw in cambase, start pose, ...).
    """

    point_index: int
    point_world: np.ndarray
    acting: object
    yaw: float
    scale: float
    object_xyz: np.ndarray
    meta: dict = field(default_factory=dict)


@dataclass
class TrialOutcome:
    """Result of one trial: ``label`` True/False, or None when discarded (``reason`` says why)."""

    label: bool | None
    reason: str
    meta: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)


class TaskEnv:
    """Shared machinery of the four environments; subclasses implement the task.

    Subclasses define ``task`` (name), ``DEFAULTS`` (config options and their defaults),
    ``_build(rng, split, **kw)`` returning a SceneInstance or Discard, and
    ``_simulate(scene, trial)`` returning (label, reason, meta, timings) after putting
    the acting object into ``scene.extras['acting_entity']`` (removed by ``_cleanup``);
    stacking also overrides ``sample_trials``.  Unknown config keys are a ValueError.
    """

    task: str = ""
    DEFAULTS: dict = {}
    BASE_DEFAULTS: dict = {
        "object_points": 1000,         # m, samples of the acting object's cloud
        "rebuild_per_trial": False,    # rebuild the scene for every trial (speed-up measurement)
        "use_sleep": True,             # stop watching once every body sleeps (exact shortcut)
        # The slow, reference-faithful path that ``o2o audit`` compares against: PhysX
        # sleeping disabled on every dynamic body and link, no early exits, every check
        # every step, the full step counts.  Combine with ``rebuild_per_trial``.
        "reference_mode": False,
        "acting_scale_range": (0.8, 1.2),
    }

    def __init__(self, assets, config: dict | None = None):
        self.assets = assets
        cfg = {**self.BASE_DEFAULTS, **self.DEFAULTS}
        for key, value in (config or {}).items():
            if key not in cfg:
                raise ValueError(f"unknown {self.task} env option {key!r}; known: {', '.join(sorted(cfg))}")
            cfg[key] = value
        self.config = cfg
        self.spec = get_task(self.task)

    # --------------------------------------------------------------- properties
    @property
    def rebuild_per_trial(self) -> bool:
        return bool(self.config["rebuild_per_trial"])

    @rebuild_per_trial.setter
    def rebuild_per_trial(self, value: bool) -> None:
        self.config["rebuild_per_trial"] = bool(value)

    # --------------------------------------------------------------- scenes
    def build_scene(self, rng: np.random.Generator, split: str, **kwargs):
        """Build, settle and snapshot one scene -> SceneInstance, or Discard(reason).

        ``kwargs`` are task-specific fixed choices used by hand-built cases (e.g. the
        heavy asset, the number of clutter items).
        """
        from o2o_core.categories import SPLITS

        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
        seed = int(rng.integers(2**31 - 1))
        return self._build_timed(seed, split, kwargs)

    def _build_timed(self, seed: int, split: str, kwargs: dict):
        t0 = time.perf_counter()
        result = self._build(np.random.default_rng(seed), split, **kwargs)
        if isinstance(result, SceneInstance):
            result.seed = seed
            result.split = split
            result.extras["build_kwargs"] = dict(kwargs)
            result.timings.setdefault("build", time.perf_counter() - t0 - result.timings.get("settle", 0.0))
        return result

    def _build(self, rng, split, **kwargs):
        raise NotImplementedError

    # --------------------------------------------------------------- masks
    def masks(self, scene: SceneInstance, scan) -> tuple[np.ndarray, np.ndarray]:
        """(applicable [n] bool, possible [n] bool) of ``scan`` via o2o_core.tasks.task_masks."""
        return task_masks(self.task, scan.xyz, scan.normals, ground=np.asarray(scan.label) == LABEL_GROUND)

    # --------------------------------------------------------------- trials
    def sample_trials(self, scene, scan, applicable, possible, rng, count: int, split: str):
        """``count`` trials at random possible points, each with a random acting object
        (category-balanced from ``split``), yaw and scale; [] when nothing is possible."""
        candidates = np.nonzero(np.asarray(possible, dtype=bool))[0]
        if len(candidates) == 0 or count <= 0:
            return []
        world = scan_points_world(scan)
        trials = []
        for idx in rng.choice(candidates, size=int(count), replace=len(candidates) < count):
            asset, yaw, s = self._random_acting(rng, split)
            trials.append(self.make_trial(scene, world[idx], asset, yaw, s, scan.cambase2world,
                                          point_index=int(idx), rng=rng))
        return trials

    def run_trial(self, scene: SceneInstance, trial: TrialSpec) -> TrialOutcome:
        """Simulate ``trial`` from the scene's snapshot; restores the snapshot afterwards.

        With ``rebuild_per_trial`` the trial runs in a fresh rebuild of the scene from its
        seed instead, straight after the build (no pack/unpack round trip at all).
        """
        timings = {}
        if self.rebuild_per_trial:
            t0 = time.perf_counter()
            fresh = self._build_timed(scene.seed, scene.split, scene.extras.get("build_kwargs", {}))
            timings["rebuild"] = time.perf_counter() - t0
            if not isinstance(fresh, SceneInstance):
                return TrialOutcome(None, f"rebuild_{fresh.reason}", {}, timings)
            target = fresh
        else:
            target = scene
        t0 = time.perf_counter()
        if target is scene:
            target.restore()      # a fresh rebuild already stands at its snapshot: no unpack
        try:
            label, reason, meta, sim_timings = self._simulate(target, trial)
        finally:
            self._cleanup(target)
            target.restore()
        timings.update(sim_timings)
        timings["trial"] = time.perf_counter() - t0
        return TrialOutcome(label, reason, meta, timings)

    def _simulate(self, scene: SceneInstance, trial: TrialSpec):
        raise NotImplementedError

    def _cleanup(self, scene: SceneInstance) -> None:
        """Remove what a trial added (the acting object); subclasses extend."""
        actor = scene.extras.pop("acting_entity", None)
        if actor is not None:
            scene.scene.remove_entity(actor)

    # --------------------------------------------------------------- helpers
    def make_trial(self, scene: SceneInstance, point_world, acting, yaw: float, scale: float,
                   cambase2world: np.ndarray | None = None, point_index: int = -1,
                   rng: np.random.Generator | None = None, orientation=None, **meta) -> TrialSpec:
        """A TrialSpec at world point ``point_world`` [3] (also used by hand-built cases).

        ``cambase2world`` [4, 4] defaults to the identity (cambase = world).
        ``orientation`` (wxyz [4]) overrides the pure yaw for the cloud (stacking's settled
        acting object); it is kept in ``meta['orientation_wxyz']``.
        """
        from .acting import acting_cloud

        c2w = np.eye(4) if cambase2world is None else np.asarray(cambase2world, dtype=np.float64)
        point_world = np.asarray(point_world, dtype=np.float64)
        if point_world.shape != (3,) or not np.isfinite(point_world).all():
            raise ValueError(f"point_world must be 3 finite numbers, got {point_world.tolist()}")
        if c2w.shape != (4, 4):
            raise ValueError(f"cambase2world must be 4x4, got shape {c2w.shape}")
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a positive number, got {scale}")
        rng = rng if rng is not None else np.random.default_rng(0)
        held = float(yaw) if orientation is None else np.asarray(orientation, dtype=np.float64)
        cloud = acting_cloud(acting, held, scale, c2w, self.config["object_points"], rng)
        if orientation is not None:
            meta["orientation_wxyz"] = [float(v) for v in held]
        cam_yaw = float(np.arctan2(c2w[1, 0], c2w[0, 0]))
        meta = {"yaw_cambase": float(_wrap(yaw - cam_yaw)), "cambase2world": c2w.tolist(), **meta}
        return TrialSpec(int(point_index), point_world, acting,
                         float(yaw), float(scale), cloud, meta)

    def _random_acting(self, rng, split, heavy: bool = False):
        """(asset, yaw, scale) drawn category-balanced from ``split``."""
        asset = self.assets.sample(rng, split, heavy=heavy)
        lo, hi = self.config["acting_scale_range"]
        return asset, float(rng.uniform(0.0, 2 * np.pi)), float(rng.uniform(lo, hi))


def _wrap(angle: float) -> float:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def scan_points_world(scan) -> np.ndarray:
    """[n, 3] scan points in world coordinates (from cambase via ``scan.cambase2world``)."""
    c2w = np.asarray(scan.cambase2world, dtype=np.float64)
    return np.asarray(scan.xyz, dtype=np.float64) @ c2w[:3, :3].T + c2w[:3, 3]
