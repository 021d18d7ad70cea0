"""The 18 household categories of the paper and the category-level split.

Paper appendix, Table "Dataset Statistics": 6 heavy (fixed-base, articulated) scene
categories and 12 small dynamic items.  Test categories (never seen in training):
bucket, dispenser, jar, kettle, microwave, safe.  The other 12 are training
categories, whose instances are split again into train/test shapes by
:func:`shape_split` (deterministic, about 75/25).
"""

from __future__ import annotations

import hashlib

HEAVY_CATEGORIES: tuple[str, ...] = (
    "cabinet", "microwave", "table", "refrigerator", "safe", "washing_machine",
)
ITEM_CATEGORIES: tuple[str, ...] = (
    "basket", "bottle", "bowl", "box", "can", "pot", "mug", "trash_can",
    "bucket", "dispenser", "jar", "kettle",
)
ALL_CATEGORIES: tuple[str, ...] = HEAVY_CATEGORIES + ITEM_CATEGORIES
TEST_CATEGORIES: frozenset[str] = frozenset(
    {"bucket", "dispenser", "jar", "kettle", "microwave", "safe"})
TRAIN_CATEGORIES: tuple[str, ...] = tuple(c for c in ALL_CATEGORIES if c not in TEST_CATEGORIES)

#: The three data splits of the paper's protocol.
SPLITS: tuple[str, ...] = ("train_cat_train_shape", "train_cat_test_shape", "test_cat")

#: Fraction of each training category's instances that are test shapes.
TEST_SHAPE_FRACTION = 0.25


def check_category(category: str) -> str:
    """Return ``category`` if known, else raise ``ValueError`` naming the valid ones."""
    if category not in ALL_CATEGORIES:
        raise ValueError(f"unknown category {category!r}; expected one of {', '.join(ALL_CATEGORIES)}")
    return category


def is_heavy(category: str) -> bool:
    """True for fixed-base articulated scene categories (cabinet, table, ...)."""
    return check_category(category) in HEAVY_CATEGORIES


def shape_split(category: str, index: int) -> str:
    """Split of instance ``index`` of ``category``: one of :data:`SPLITS`.

    Test categories always give ``test_cat``.  Inside a training category the split is a
    pure function of (category, index): a hash, so it is stable across machines and
    Python versions and about :data:`TEST_SHAPE_FRACTION` of instances are test shapes.
    """
    check_category(category)
    if category in TEST_CATEGORIES:
        return "test_cat"
    digest = hashlib.sha256(f"{category}/{int(index)}".encode()).digest()
    u = int.from_bytes(digest[:8], "little") / 2.0**64
    return "train_cat_test_shape" if u < TEST_SHAPE_FRACTION else "train_cat_train_shape"


def categories_for_split(split: str, heavy: bool | None = None) -> tuple[str, ...]:
    """Categories whose instances appear in ``split`` (optionally only heavy / only items)."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    cats = [c for c in ALL_CATEGORIES if (c in TEST_CATEGORIES) == (split == "test_cat")]
    if heavy is not None:
        cats = [c for c in cats if (c in HEAVY_CATEGORIES) == heavy]
    return tuple(cats)
