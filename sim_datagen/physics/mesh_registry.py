"""Which visual meshes belong to which SAPIEN entity (for cameras).

SAPIEN entities do not take Python attributes, so the loaders record each entity's
visual meshes here, keyed by ``entity.global_id`` (unique in a process, never reused).
Entries hold references to the asset's meshes plus a scale, not copies.  The table is
bounded (oldest entries dropped) so a long data-generation run does not grow forever.
"""

from __future__ import annotations

from collections import OrderedDict

import trimesh

MAX_ENTRIES = 200_000
_REGISTRY: OrderedDict[int, tuple[list[trimesh.Trimesh], float]] = OrderedDict()


def register(entity, meshes: list[trimesh.Trimesh], scale: float = 1.0) -> None:
    """Record ``meshes`` (entity frame, before ``scale``) as what ``entity`` looks like."""
    _REGISTRY[entity.global_id] = (list(meshes), float(scale))
    while len(_REGISTRY) > MAX_ENTRIES:
        _REGISTRY.popitem(last=False)


def lookup(entity) -> tuple[list[trimesh.Trimesh], float] | None:
    """(meshes in the entity frame before scaling, scale) recorded for ``entity``, or None."""
    return _REGISTRY.get(entity.global_id)
