"""Hand-built fitting cases on cabinet 0 (shared by the tests/test_env_fitting*.py files)."""

from __future__ import annotations

import numpy as np

SPLIT = "train_cat_train_shape"


def drawer_open_scene(env, lib, fraction: float = 1.0, seed: int = 0):
    """Cabinet 0 with only its drawer opened to ``fraction`` of its range (the door closed)."""
    from sim_datagen.envs import SceneInstance

    scene = env.build_scene(np.random.default_rng(seed), SPLIT, heavy=lib.get("cabinet", 0),
                            open_joints=["drawer_0_joint"], open_fraction=fraction)
    assert isinstance(scene, SceneInstance), scene
    return scene


def on_drawer(scene, lib, x_link: float):
    """(world point [3] on drawer 0's up surface at link-frame x, the surface's clearance m);
    at x_link -0.15 the point is outside the cabinet when the drawer is fully open."""
    import sapien

    art = scene.extras["articulation"]
    link = next(l for l in art.links if l.name == "drawer_0")
    part = next(p for p in lib.get("cabinet", 0).parts if p.link == "drawer_0")
    surface = part.up_surfaces[0]
    return np.asarray((link.entity_pose * sapien.Pose([x_link, 0.0, surface.z])).p), surface.clearance
