"""The asset library: procedural instances of the 18 categories, plus a user's real data.

    lib = AssetLibrary(cache_dir=None, catalog=None)
    asset = lib.get("mug", 7, seed=0)                   # pure function of (category, index, seed)
    asset = lib.sample(rng, "train_cat_train_shape", heavy=False)

Procedural instances exist for every index >= 0; :data:`POOL_SIZE` bounds the indices that
:meth:`AssetLibrary.sample` draws from.  With a ``catalog`` (a YAML file or a folder of
real data, :mod:`sim_datagen.assets.catalog`), categories found there are served from it
(index i = the i-th entry of that category; its split comes from its content) and the
others stay procedural (or are unavailable with ``procedural=False``).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np

from o2o_core.categories import categories_for_split, check_category, is_heavy, shape_split

from .asset import Asset, normalize_item_frame
from .seeding import instance_rng

#: Indices 0..POOL_SIZE-1 are what :meth:`AssetLibrary.sample` draws from.
POOL_SIZE = 400
#: Generated assets kept in memory per library (most recently used).
MEMO_SIZE = 256


def item_generators() -> dict:
    """category -> generator(rng) -> ItemGeometry."""
    from . import items_bottles, items_containers
    return {**items_containers.GENERATORS, **items_bottles.GENERATORS}


def articulated_generators() -> dict:
    """category -> generator(rng) -> (ArticulatedSpec, density, meta)."""
    from . import articulated_appliances, articulated_furniture
    return {**articulated_furniture.GENERATORS, **articulated_appliances.GENERATORS}


def procedural_asset(category: str, index: int, seed: int = 0, cache_dir: Path | None = None) -> Asset:
    """Generate instance ``index`` of ``category`` (deterministic in its three inputs)."""
    check_category(category)
    rng = instance_rng(category, index, seed)
    if is_heavy(category):
        spec, density, meta = articulated_generators()[category](rng)
        return Asset(category, int(index), int(seed), "procedural", "articulated", density=density,
                     spec=spec, cache_dir=cache_dir, meta=meta)
    geo = item_generators()[category](rng)
    visual, parts = normalize_item_frame(geo.visual, geo.parts)
    return Asset(category, int(index), int(seed), "procedural", "item", density=geo.density,
                 visual_mesh=visual, collision_parts=parts, cache_dir=cache_dir, meta=geo.meta)


class AssetLibrary:
    """All assets the task environments use; one interface for every source.

    Args:
        cache_dir: where URDFs, exported meshes and convex decompositions are written
            (default ``$O2O_ASSET_CACHE`` or ``<tmp>/o2o_assets``).
        catalog: a YAML catalogue file or a folder of real data (PartNet-Mobility model
            folders, ShapeNet models, URDF/mesh files), or an already loaded
            :class:`~sim_datagen.assets.catalog.Catalog`.  ``None``: procedural only.
        procedural: when False, categories missing from the catalogue are not available.
        pool_size: indices ``sample`` draws from for procedural categories.
    """

    def __init__(self, cache_dir=None, catalog=None, procedural: bool = True, pool_size: int = POOL_SIZE):
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        if catalog is not None and not hasattr(catalog, "entries"):
            from .catalog import load_catalog
            catalog = load_catalog(catalog)
        self.catalog = catalog
        self.procedural = bool(procedural)
        if pool_size < 4:
            raise ValueError(f"pool_size must be >= 4, got {pool_size}")
        self.pool_size = int(pool_size)
        self._memo: OrderedDict[tuple, Asset] = OrderedDict()
        self._indices: dict[tuple[str, str], list[int]] = {}

    # ------------------------------------------------------------------ lookup
    def real_count(self, category: str) -> int:
        """Number of catalogue entries of ``category`` (0 without a catalogue)."""
        return len(self.catalog.entries.get(category, ())) if self.catalog is not None else 0

    def get(self, category: str, index: int, seed: int = 0) -> Asset:
        """Instance ``index`` of ``category``; the same inputs always give the same asset."""
        check_category(category)
        index, seed = int(index), int(seed)
        if index < 0:
            raise ValueError(f"asset index must be >= 0, got {index}")
        key = (category, index, seed)
        if key in self._memo:
            self._memo.move_to_end(key)
            return self._memo[key]
        n_real = self.real_count(category)
        if n_real:
            if index >= n_real:
                raise ValueError(f"catalogue has {n_real} {category} assets; index {index} is out of range")
            asset = self.catalog.load(category, index, seed, self.cache_dir)
        elif self.procedural:
            asset = procedural_asset(category, index, seed, self.cache_dir)
        else:
            raise ValueError(f"no {category} assets: not in the catalogue and procedural=False")
        self._memo[key] = asset
        while len(self._memo) > MEMO_SIZE:
            self._memo.popitem(last=False)
        return asset

    def indices(self, category: str, split: str) -> list[int]:
        """Instance indices of ``category`` that belong to ``split``."""
        key = (category, split)
        if key not in self._indices:
            n_real = self.real_count(category)
            if n_real:     # real entries: split by content (sim_datagen.assets.catalog, Splits)
                self._indices[key] = [i for i in range(n_real) if self.catalog.split_of(category, i) == split]
            else:
                n = self.pool_size if self.procedural else 0
                self._indices[key] = [i for i in range(n) if shape_split(category, i) == split]
        return self._indices[key]

    def categories(self, split: str, heavy: bool | None = None) -> tuple[str, ...]:
        """Categories with at least one instance in ``split``."""
        return tuple(c for c in categories_for_split(split, heavy) if self.indices(c, split))

    def sample(self, rng: np.random.Generator, split: str, heavy: bool, seed: int = 0) -> Asset:
        """Category-balanced draw: a uniform category of ``split``, then a uniform instance of it."""
        cats = self.categories(split, heavy)
        if not cats:
            raise ValueError(f"no {'heavy' if heavy else 'item'} categories available for split {split!r}")
        category = cats[int(rng.integers(len(cats)))]
        pool = self.indices(category, split)
        return self.get(category, pool[int(rng.integers(len(pool)))], seed)
