"""PartNet-Mobility model folders: ``mobility.urdf``, ``meta.json``, ``semantics.txt``.

* category: ``meta.json``'s ``model_cat`` through :data:`MODEL_CATEGORIES` (or given);
* roles: ``semantics.txt`` lines ``<link> <joint kind> <semantic>`` (e.g. ``link_0 slider
  drawer``, ``link_1 hinge door``): drawer / door / shelf / body;
* frame: PartNet-Mobility URDFs are z up with the front towards -x (the reference code's
  cameras look from -x), so the default ``front`` is ``-x`` (turned to our +x).

Heavy categories become articulated assets (URDF physics, cached convex pieces); item
categories become rigid items from the merged visual at the closed pose (the paper's
acting objects have their joints locked too).
"""

from __future__ import annotations

import json
from pathlib import Path

from o2o_core.categories import ALL_CATEGORIES, is_heavy

from .real_articulated import articulated_from_urdf
from .real_items import item_from_mesh_file, write_merged_mesh
from .urdf_model import merged_visual, parse_urdf

MODEL_CATEGORIES = {
    "StorageFurniture": "cabinet", "Microwave": "microwave", "Table": "table", "Refrigerator": "refrigerator",
    "Safe": "safe", "WashingMachine": "washing_machine", "Basket": "basket", "Bottle": "bottle",
    "Bowl": "bowl", "Box": "box", "Can": "can", "KitchenPot": "pot", "Pot": "pot", "Mug": "mug",
    "TrashCan": "trash_can", "Bucket": "bucket", "Dispenser": "dispenser", "Jar": "jar", "Kettle": "kettle",
}


def is_partnet_folder(folder) -> bool:
    folder = Path(folder)
    return (folder / "mobility.urdf").is_file()


def read_category(folder) -> str:
    """Our category of a PartNet-Mobility folder, from ``meta.json``'s ``model_cat``."""
    meta_path = Path(folder) / "meta.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path} missing (needed for the category; or give one)")
    model_cat = json.loads(meta_path.read_text()).get("model_cat", "")
    cat = MODEL_CATEGORIES.get(model_cat)
    if cat is None and model_cat.lower() in ALL_CATEGORIES:
        cat = model_cat.lower()
    if cat is None:
        raise ValueError(f"{meta_path}: model_cat {model_cat!r} is none of our categories")
    return cat


def read_roles(folder) -> dict[str, str]:
    """link -> role from ``semantics.txt`` (missing file: empty)."""
    path = Path(folder) / "semantics.txt"
    roles = {}
    if not path.is_file():
        return roles
    for line in path.read_text().splitlines():
        fields = line.split()
        if len(fields) < 3:
            continue
        link, kind, semantic = fields[0], fields[1], " ".join(fields[2:]).lower()
        if "drawer" in semantic or kind == "slider":
            roles[link] = "drawer"
        elif "door" in semantic or "lid" in semantic:
            roles[link] = "door"
        elif "shelf" in semantic:
            roles[link] = "shelf"
        else:
            roles[link] = "body"
    return roles


def load_partnet(folder, index: int, seed: int, cache_dir, category: str | None = None,
                 up: str = "z", front: str = "-x", size: float | None = None, keep_units: bool = False):
    """An :class:`~sim_datagen.assets.Asset` from one PartNet-Mobility model folder."""
    folder = Path(folder)
    if not is_partnet_folder(folder):
        raise FileNotFoundError(f"{folder} has no mobility.urdf")
    category = category or read_category(folder)
    urdf = folder / "mobility.urdf"
    if is_heavy(category):
        return articulated_from_urdf(urdf, category, index, seed, "partnet", cache_dir, up=up, front=front,
                                     size=size, keep_units=keep_units, roles=read_roles(folder))
    model = parse_urdf(urdf)
    closed = {j.name: j.limits[0] for j in model.movable_joints()}
    merged = write_merged_mesh(merged_visual(model, closed), cache_dir, f"partnet-{folder.name}")
    asset = item_from_mesh_file(merged, category, index, seed, "partnet", cache_dir, up=up, front=front,
                                size=size, keep_units=keep_units)
    asset.meta["folder"] = str(folder)
    return asset
