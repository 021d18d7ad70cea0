"""Deterministic random streams: an instance is a pure function of (category, index, seed)."""

from __future__ import annotations

import hashlib

import numpy as np


def instance_rng(category: str, index: int, seed: int = 0) -> np.random.Generator:
    """A ``np.random.Generator`` seeded from sha256("category/index/seed").

    Independent of Python's hash randomisation, the process, the machine and the time, so
    the same three inputs always give the same geometry (and byte-identical files).
    """
    if int(index) < 0:
        raise ValueError(f"asset index must be >= 0, got {index}")
    digest = hashlib.sha256(f"o2o-asset/{category}/{int(index)}/{int(seed)}".encode()).digest()
    return np.random.Generator(np.random.PCG64(int.from_bytes(digest[:16], "little")))


def uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    """One float drawn uniformly from the closed range ``lo_hi``."""
    return float(rng.uniform(lo_hi[0], lo_hi[1]))
