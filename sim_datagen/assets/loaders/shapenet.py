"""ShapeNetCore v2 models: ``<model>/models/model_normalized.obj``.

ShapeNetCore v2 is +y up and unit-normalised (box diagonal 1), so models are turned y-up
-> z-up and scaled to the category's real-world size range
(:mod:`sim_datagen.assets.size_ranges`).  The category comes from the synset folder name
(:data:`SYNSETS`) unless given.  All our ShapeNet categories are items; a heavy category
(cabinet, table, ...) becomes a single-link articulated asset without joints.
"""

from __future__ import annotations

from pathlib import Path

from o2o_core.categories import is_heavy

from .generic_file import heavy_from_mesh_file
from .real_items import item_from_mesh_file

SYNSETS = {
    "02801938": "basket", "02876657": "bottle", "02880940": "bowl", "02946921": "can", "03593526": "jar",
    "03797390": "mug", "03991062": "pot", "02747177": "trash_can", "02933112": "cabinet",
    "04379243": "table", "03761084": "microwave", "04554684": "washing_machine",
}
MODEL_FILE = Path("models") / "model_normalized.obj"


def is_shapenet_folder(folder) -> bool:
    return (Path(folder) / MODEL_FILE).is_file()


def load_shapenet(folder, index: int, seed: int, cache_dir, category: str | None = None,
                  size: float | None = None):
    """An :class:`~sim_datagen.assets.Asset` from one ShapeNetCore v2 model folder."""
    folder = Path(folder)
    if not is_shapenet_folder(folder):
        raise FileNotFoundError(f"{folder / MODEL_FILE} not found")
    if category is None:
        category = SYNSETS.get(folder.parent.name)
        if category is None:
            raise ValueError(f"{folder}: synset {folder.parent.name!r} is none of ours; give a category")
    mesh = folder / MODEL_FILE
    if is_heavy(category):
        return heavy_from_mesh_file(mesh, category, index, seed, "shapenet", cache_dir, up="y", size=size)
    asset = item_from_mesh_file(mesh, category, index, seed, "shapenet", cache_dir, up="y", size=size)
    asset.meta["folder"] = str(folder)
    return asset
