"""SAPIEN 3 physics helpers: the paper's scene settings, asset loaders, world meshes, drives.

    from sim_datagen.physics import make_scene, load_item, load_articulated, entity_world_meshes
"""

from .drives import (
    drive_joint,
    drive_to_limit,
    joint_by_name,
    joint_qpos,
    release_joint,
    set_joint_qpos,
    tilt_deg,
)
from .loading import load_articulated, load_item
from .scene import TIMESTEP, add_ground, apply_paper_settings, make_scene
from .world_meshes import entity_world_meshes

__all__ = [
    "make_scene", "add_ground", "apply_paper_settings", "TIMESTEP", "load_item",
    "load_articulated", "entity_world_meshes", "drive_joint", "drive_to_limit", "release_joint",
    "joint_by_name", "joint_qpos", "set_joint_qpos", "tilt_deg",
]
