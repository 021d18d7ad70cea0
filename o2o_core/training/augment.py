"""Label-preserving augmentation of one trial (rules and reasons: training/config.py).

Frame: cambase (z up).  All three arrays are transformed by the same rigid yaw about z,
the same optional mirror y -> -y and the same isotropic scale, so the acting object keeps
its pose relative to the scene.  Normals get the rotation and mirror only.
"""

from __future__ import annotations

import numpy as np

from o2o_core.training.config import AugmentConfig


def random_transform(rng: np.random.Generator, config: AugmentConfig) -> tuple[np.ndarray, float]:
    """Draw one augmentation: (linear part [3, 3] without scale, scale factor)."""
    yaw = np.deg2rad(config.yaw_range_deg) * rng.uniform(-1.0, 1.0)
    c, s = np.cos(yaw), np.sin(yaw)
    linear = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if config.mirror_y and rng.random() < 0.5:
        linear = linear @ np.diag([1.0, -1.0, 1.0])
    scale = 1.0 + config.scale_jitter * rng.uniform(-1.0, 1.0)
    return linear.astype(np.float32), float(scale)


def augment_trial(scene_xyz: np.ndarray, scene_normals: np.ndarray, object_xyz: np.ndarray,
                  rng: np.random.Generator, config: AugmentConfig
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply one random augmentation to a trial.

    Args:
        scene_xyz: [n, 3] f32 scan points, cambase.
        scene_normals: [n, 3] f32 unit normals, cambase.
        object_xyz: [m, 3] f32 acting object, cambase orientation, box-centred.
        rng: the sample's generator (decides the transform).
        config: ranges.

    Returns:
        (scene_xyz [n, 3], scene_normals [n, 3], object_xyz [m, 3]), float32.
    """
    scene, normals, objects = augment_group(scene_xyz, scene_normals, [object_xyz], rng, config)
    return scene, normals, objects[0]


def augment_group(scene_xyz: np.ndarray, scene_normals: np.ndarray, objects: list,
                  rng: np.random.Generator, config: AugmentConfig
                  ) -> tuple[np.ndarray, np.ndarray, list]:
    """One random augmentation applied to a scan and every acting object scored on it
    (a grouped batch's group: one transform, so the scene is encoded once).

    scene_xyz [n, 3], scene_normals [n, 3], objects: list of [m, 3] clouds, all float32
    cambase; returns the transformed (scene_xyz, scene_normals, objects).
    """
    linear, scale = random_transform(rng, config)
    rot_t = linear.T
    return ((scene_xyz @ rot_t) * scale).astype(np.float32), \
        (scene_normals @ rot_t).astype(np.float32), \
        [((obj @ rot_t) * scale).astype(np.float32) for obj in objects]
