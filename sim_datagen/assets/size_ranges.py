"""Real-world size of each category: the range of its largest box dimension (metres).

Used to scale real meshes that come unit-normalised (ShapeNet) or in unknown units to a
plausible size, and documented with the generators (whose full tables give per-axis
ranges).  A real asset's target size is drawn from this range by its (category, index,
seed) stream, so it is deterministic too.
"""

from __future__ import annotations

from o2o_core.categories import check_category

LARGEST_DIMENSION: dict[str, tuple[float, float]] = {
    "cabinet": (0.45, 1.40), "microwave": (0.40, 0.60), "table": (0.60, 1.60),
    "refrigerator": (0.80, 1.90), "safe": (0.30, 0.70), "washing_machine": (0.80, 0.90),
    "basket": (0.20, 0.40), "bottle": (0.18, 0.32), "bowl": (0.12, 0.22), "box": (0.08, 0.35),
    "can": (0.07, 0.17), "pot": (0.16, 0.30), "mug": (0.08, 0.14), "trash_can": (0.22, 0.40),
    "bucket": (0.20, 0.40), "dispenser": (0.13, 0.22), "jar": (0.08, 0.18), "kettle": (0.16, 0.28),
}


def largest_dimension_range(category: str) -> tuple[float, float]:
    """(lo, hi) metres of the largest box dimension of ``category``."""
    return LARGEST_DIMENSION[check_category(category)]
