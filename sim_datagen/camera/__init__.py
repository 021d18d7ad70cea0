"""Partial-scan cameras (the scan interface; docs/architecture.md): open3d ray casting on the CPU, SAPIEN where Vulkan exists.

    from sim_datagen.camera import Camera, Scan, CameraPose
"""

from .camera import BACKENDS, DEFAULT_DISTANCE, Camera, EmptyScanError, Scan
from .intrinsics import DepthImage, Intrinsics
from .pose import CameraPose, cambase_from_cam2world, look_at_cam2world, pose_from_spherical

__all__ = ["Camera", "Scan", "EmptyScanError", "CameraPose", "Intrinsics", "DepthImage", "BACKENDS", "DEFAULT_DISTANCE",
           "cambase_from_cam2world", "look_at_cam2world", "pose_from_spherical"]
