"""Generation speed of the procedural library (``o2o assets bench``).

Times ``procedural_asset`` per instance (a fresh generation, no memo), and for articulated
assets also building every link's visual meshes (what a camera needs), since their spec
alone is cheap.  Reports medians per category and over all items / all articulated.
"""

from __future__ import annotations

import time

import numpy as np

from o2o_core.categories import ALL_CATEGORIES, is_heavy

from .library import procedural_asset


def time_instance(category: str, index: int, seed: int = 0) -> float:
    """Seconds to generate one instance (articulated: spec + link visual meshes)."""
    t0 = time.perf_counter()
    asset = procedural_asset(category, index, seed)
    if asset.kind == "articulated":
        asset.link_meshes()
    return time.perf_counter() - t0


def run_bench(count: int = 20, categories=None, start: int = 0, progress: bool = True) -> dict:
    """Median milliseconds per category over ``count`` instances each, plus group medians."""
    from tqdm import tqdm
    categories = list(categories or ALL_CATEGORIES)
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    per_cat, groups = {}, {"item": [], "articulated": []}
    todo = [(c, i) for c in categories for i in range(start, start + count)]
    for c in categories:                     # warm-up (imports, first manifold call)
        procedural_asset(c, 10**6)
    times: dict[str, list[float]] = {c: [] for c in categories}
    for c, i in tqdm(todo, desc="assets bench", disable=not progress):
        times[c].append(time_instance(c, i) * 1000)
    for c in categories:
        per_cat[c] = float(np.median(times[c]))
        groups["articulated" if is_heavy(c) else "item"] += times[c]
    return {"count_per_category": count,
            "median_ms": per_cat,
            "p90_ms": {c: float(np.percentile(times[c], 90)) for c in categories},
            "median_ms_items": float(np.median(groups["item"])) if groups["item"] else None,
            "median_ms_articulated": float(np.median(groups["articulated"])) if groups["articulated"] else None}
