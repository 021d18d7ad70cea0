"""Asset library: procedural instances of the paper's 18 categories and real-data loaders.

    from sim_datagen.assets import AssetLibrary, Asset, PartInfo
    lib = AssetLibrary()
    mug = lib.get("mug", 0)              # item: .visual_mesh, .collision_parts, .density, .size
    cab = lib.get("cabinet", 3)          # articulated: .parts, .link_meshes(), .urdf_collision_only_path

Size ranges per category are documented in the generator modules
(items_containers, items_bottles, articulated_furniture, articulated_appliances).
"""

from .articulated_spec import ArticulatedSpec, BoxShape, JointSpec, LinkSpec, UpSurface
from .asset import Asset, PartInfo
from .library import AssetLibrary, procedural_asset

__all__ = ["AssetLibrary", "Asset", "PartInfo", "UpSurface", "ArticulatedSpec", "BoxShape", "JointSpec",
           "LinkSpec", "procedural_asset"]
