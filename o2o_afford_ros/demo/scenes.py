"""Scenes for ``o2o demo``: a generated scan of a task scene plus the acting object's cloud.

Two sources, both real data from our simulator:

* ``generate(task, seed)`` builds a scene with sim_datagen (the task environment of
  ``sim_datagen.envs`` and the ray-casting camera of ``sim_datagen.camera``) and draws an acting object from the
  environment's trial sampler: a cluttered table for placement, a cabinet with an open
  drawer for fitting.  It runs in the publishing process (the node never imports
  sim_datagen).
* ``load_shipped(task)`` reads the small PLY scans that ``write_shipped`` saved from such a
  generated scene under ``o2o_afford_ros/demo/data/`` (no simulator needed at demo time).

Frames: the scan and the object are in cambase (z up, metres); the object is box-centred.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEMO_TASKS = ("placement", "fitting")
DATA_DIR = Path(__file__).resolve().parent / "data"
#: Split the demo scenes are drawn from: training categories, shapes held out from training.
DEMO_SPLIT = "train_cat_test_shape"
#: The heavy object of each demo scene and the environment's fixed build choices.
DEMO_SETUPS = {
    "placement": dict(category="table", build=dict(clutter=4)),        # a cluttered table
    "fitting": dict(category="cabinet", build=dict(open_joints=[0], open_fraction=1.0)),  # drawer 0 fully open
}


@dataclass
class DemoScene:
    """One demo input: scene_xyz [n, 3] f32, scene_normals [n, 3] f32 (or None),
    object_xyz [m, 3] f32 (box-centred, oriented as held), all cambase; meta: provenance."""

    task: str
    scene_xyz: np.ndarray
    scene_normals: np.ndarray | None
    object_xyz: np.ndarray
    meta: dict = field(default_factory=dict)

    def describe(self) -> str:
        m = self.meta
        return (f"{self.task}: scene {m.get('scene_category', '?')} ({len(self.scene_xyz)} points), "
                f"acting object {m.get('object_category', '?')} ({len(self.object_xyz)} points)")


def _paths(task: str, data_dir: Path) -> tuple[Path, Path, Path]:
    return data_dir / f"{task}_scene.ply", data_dir / f"{task}_object.ply", data_dir / f"{task}.json"


def has_shipped(task: str, data_dir: Path = DATA_DIR) -> bool:
    return all(p.is_file() for p in _paths(task, data_dir))


def load_shipped(task: str, data_dir: Path = DATA_DIR) -> DemoScene:
    """The shipped scan of ``task``; FileNotFoundError naming the missing file."""
    from o2o_core.io import read_ply

    scene_path, object_path, meta_path = _paths(task, data_dir)
    for path in (scene_path, object_path, meta_path):
        if not path.is_file():
            raise FileNotFoundError(f"demo data {path} not found (regenerate: o2o demo --source generate --save)")
    scene, obj = read_ply(scene_path), read_ply(object_path)
    return DemoScene(task, scene.xyz, scene.normals, obj.xyz, json.loads(meta_path.read_text()))


def write_shipped(demo: DemoScene, data_dir: Path = DATA_DIR) -> list[Path]:
    """Save ``demo`` as the shipped scan of its task -> written paths."""
    from o2o_core.io import write_ply

    data_dir.mkdir(parents=True, exist_ok=True)
    scene_path, object_path, meta_path = _paths(demo.task, data_dir)
    write_ply(scene_path, demo.scene_xyz, normals=demo.scene_normals)
    write_ply(object_path, demo.object_xyz)
    meta_path.write_text(json.dumps(demo.meta, indent=2, sort_keys=True) + "\n")
    return [scene_path, object_path, meta_path]


def generate(task: str, seed: int = 0, n_points: int = 10000, max_tries: int = 20) -> DemoScene:
    """Build, settle and scan one ``task`` scene with sim_datagen and pick an acting object.

    The heavy object and build choices come from :data:`DEMO_SETUPS` (other tasks: the
    environment's own random draw).  Tries successive seeds until a scene settles and the trial sampler yields an object;
    RuntimeError if none does within ``max_tries``.
    """
    from sim_datagen.assets import AssetLibrary
    from sim_datagen.camera import Camera
    from sim_datagen.envs import make_env

    library = AssetLibrary()
    env = make_env(task, library)
    camera = Camera(backend="open3d")
    setup = DEMO_SETUPS.get(task, dict(category=None, build={}))
    pool = library.indices(setup["category"], DEMO_SPLIT) if setup["category"] else []
    reasons = []
    for attempt in range(max_tries):
        rng = np.random.default_rng(seed + attempt)
        build = dict(setup["build"])
        if pool:
            build["heavy"] = library.get(setup["category"], pool[(seed + attempt) % len(pool)])
        scene = env.build_scene(rng, DEMO_SPLIT, **build)
        if not scene:
            reasons.append(getattr(scene, "reason", "discarded"))
            continue
        pose = camera.sample_pose(rng, scene.center)
        scan = camera.scan(scene.meshes(), pose, n_points=n_points, rng=rng)
        applicable, possible = env.masks(scene, scan)
        trials = env.sample_trials(scene, scan, applicable, possible, rng, 1, DEMO_SPLIT)
        if not trials:
            reasons.append("no trial")
            continue
        trial = trials[0]
        meta = dict(task=task, seed=seed + attempt, split=DEMO_SPLIT, n_points=int(len(scan.xyz)),
                    scene_category=str(scene.meta.get("category", scene.meta.get("scene_category", "?"))),
                    scene_meta={k: v for k, v in scene.meta.items() if isinstance(v, (str, int, float, bool))},
                    clutter_items=len(scene.meta.get("clutter", [])),
                    open_mask=[bool(v) for v in scene.meta.get("open_mask", [])],
                    object_category=str(getattr(trial.acting, "category", "?")),
                    object_index=int(getattr(trial.acting, "index", -1)),
                    object_yaw=float(trial.yaw), object_scale=float(trial.scale),
                    camera=dict(azimuth=float(getattr(pose, "azimuth", 0.0)),
                                altitude=float(getattr(pose, "altitude", 0.0))),
                    generator="sim_datagen envs + open3d camera (o2o_afford_ros.demo.scenes.generate)")
        return DemoScene(task, np.asarray(scan.xyz, np.float32), np.asarray(scan.normals, np.float32),
                         np.asarray(trial.object_xyz, np.float32), meta)
    raise RuntimeError(f"no usable {task} scene in {max_tries} tries: {', '.join(reasons[-3:])}")


def get_scene(task: str, source: str = "auto", seed: int = 0) -> DemoScene:
    """``source``: shipped | generate | auto (shipped when present, else generate)."""
    if source not in ("auto", "shipped", "generate"):
        raise ValueError(f"source must be auto, shipped or generate, got {source!r}")
    if source == "shipped" or (source == "auto" and has_shipped(task)):
        return load_shipped(task)
    return generate(task, seed)
