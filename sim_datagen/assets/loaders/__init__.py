"""Loaders for a user's real data: PartNet-Mobility, ShapeNetCore v2, plain URDF/mesh files.

Every loader returns the same :class:`~sim_datagen.assets.Asset` interface as the
procedural library; concave collision meshes get a cached coacd decomposition.
"""

from .generic_file import load_file
from .partnet_mobility import load_partnet
from .shapenet import load_shapenet

__all__ = ["load_partnet", "load_shapenet", "load_file"]
