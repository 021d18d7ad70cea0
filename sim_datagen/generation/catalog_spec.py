"""The real-asset catalogue of a generation run: checked once in the parent, reloaded by workers.

    spec = resolve_catalog("real.yaml", procedural=True)      # parent: check, digest, report
    lib = library_from_spec(spec)                             # worker: the same AssetLibrary

:func:`resolve_catalog` reads the catalogue (:mod:`sim_datagen.assets.catalog`), loads
every entry once the way a worker will (file, convex pieces, the collision URDF, then a
physics-only SAPIEN scene) and returns the *spec*, a JSON-able dict that goes into the
plan identity (so into ``plan.json``, every shard's config and ``manifest.json``'s
``config``) and into every job's config::

    {"path": "/abs/real.yaml", "digest": "<sha256>", "procedural": true,
     "entries": {"table": 1, "box": 1}, "skipped_count": 1,
     "skipped": [{"path": "meshes/broken.obj", "category": "mug", "reason": "... holds no triangles"}]}

An entry that cannot be used is reported once here (the caller prints ``skipped``) and left
out; workers never load it.  ``digest`` is :func:`~sim_datagen.assets.catalog.catalog_digest`
of the catalogue as read (skipped entries do not count); a worker that reads another digest
from ``path`` (the files changed during the run) stops with an error.  Paths in ``skipped``
are relative to the catalogue's folder (the YAML file's folder, or the scanned folder), so
a moved catalogue keeps its identity; ``path`` itself, and the wording of the reasons, are
not part of it (:func:`~sim_datagen.generation.plan.comparable`).  On a Ray cluster ``path`` must be
readable on every node, as ``--out`` must be writable.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

_LIBRARIES: dict[str, object] = {}     # per process: json(spec) -> AssetLibrary


def _root(source: Path) -> Path:
    return source if source.is_dir() else source.parent


def _relative(path, root: Path) -> str:
    try:
        return os.path.relpath(Path(path).resolve(), root)
    except ValueError:
        return str(path)


def _relative_reason(reason: str, root: Path) -> str:
    return reason.replace(str(root) + os.sep, "")


def check_entry(catalog, category: str, index: int, cache_dir=None) -> None:
    """Load entry ``index`` of ``category`` as a worker would; raise on any problem.

    Builds the asset (mesh, convex pieces, collision URDF), checks its size and mass, and
    loads it into a physics-only SAPIEN scene.
    """
    import numpy as np

    from sim_datagen.physics import load_articulated, load_item, make_scene

    asset = catalog.load(category, index, 0, cache_dir)
    size = np.asarray(asset.size, dtype=float)
    if size.shape != (3,) or not np.isfinite(size).all() or (size <= 0).any():
        raise ValueError(f"its box size {size.tolist()} is not three positive numbers")
    scene = make_scene()
    if asset.kind == "item":
        if not asset.collision_parts or not asset.mass > 0:
            raise ValueError("it has no collision volume (a flat or open mesh?)")
        load_item(scene, asset)
    else:
        load_articulated(scene, asset)          # writes (and caches) the collision URDF


def resolve_catalog(source, procedural: bool = True, cache_dir=None) -> dict:
    """The run's catalogue spec (module doc); ValueError when nothing in it can be used."""
    from sim_datagen.assets.catalog import catalog_digest, load_catalog

    source = Path(source).resolve()
    catalog = load_catalog(source, lenient=True)
    digest = catalog_digest(catalog)
    root = _root(source)
    skipped = [{"path": _relative(s.path, root), "category": None, "reason": _relative_reason(s.reason, root)}
               for s in catalog.skipped]
    for category in sorted(catalog.entries):
        for index, entry in enumerate(catalog.entries[category]):
            try:
                check_entry(catalog, category, index, cache_dir)
            except Exception as exc:       # any loader or physics failure: skip the entry, keep going
                reason = f"{type(exc).__name__}: {exc}" if not isinstance(exc, (ValueError, OSError)) else str(exc)
                skipped.append({"path": _relative(entry.path, root), "category": category,
                                "reason": _relative_reason(reason, root)})
    usable = usable_catalog(catalog, skipped, root)
    if not usable.entries:
        details = "; ".join(f"{s['path']}: {s['reason']}" for s in skipped) or "no entries"
        raise ValueError(f"catalogue {source} has no usable asset ({details})")
    return {"path": str(source), "digest": digest, "procedural": bool(procedural),
            "entries": {c: len(v) for c, v in sorted(usable.entries.items())},
            "skipped_count": len(skipped), "skipped": skipped}


def usable_catalog(catalog, skipped: list, root: Path):
    """``catalog`` without the entries that ``skipped`` names (by category and relative path)."""
    names = {(s["category"], s["path"]) for s in skipped if s.get("category")}
    drop = {e for cat, entries in catalog.entries.items() for e in entries
            if (cat, _relative(e.path, root)) in names}
    return catalog.without(drop)


def library_from_spec(spec: dict, cache_dir=None):
    """The AssetLibrary a worker generates from (cached per process); ValueError when the
    catalogue's files changed since :func:`resolve_catalog`."""
    from sim_datagen.assets import AssetLibrary
    from sim_datagen.assets.catalog import catalog_digest, load_catalog

    key = json.dumps(spec, sort_keys=True)
    if key not in _LIBRARIES:
        source = Path(spec["path"])
        catalog = load_catalog(source, lenient=True)
        digest = catalog_digest(catalog)
        if digest != spec["digest"]:
            raise ValueError(f"catalogue {source} changed since this run started (digest {digest[:12]} now, "
                             f"{spec['digest'][:12]} in the plan); restore it or start a new --out")
        usable = usable_catalog(catalog, spec["skipped"], _root(source))
        _LIBRARIES[key] = AssetLibrary(cache_dir=cache_dir, catalog=usable, procedural=spec["procedural"])
    return _LIBRARIES[key]


#: What each task draws from the library: placement and fitting a heavy scene object and
#: items (acting, clutter); pushing and stacking items only.
TASK_NEEDS = {"placement": ("heavy", "item"), "fitting": ("heavy", "item"), "pushing": ("item",),
              "stacking": ("item",)}


def split_summary(spec: dict, task: str, split: str) -> str:
    """One line: which categories of ``split`` come from the catalogue and which are procedural.

    ValueError when ``split`` has no category of a kind ``task`` needs (:data:`TASK_NEEDS`).
    """
    from o2o_core.categories import categories_for_split

    lib = library_from_spec(spec)
    parts, missing = [], []
    for kind in ("heavy", "item"):
        heavy = kind == "heavy"
        real = [f"{c} x{len(lib.indices(c, split))}" for c in categories_for_split(split, heavy)
                if lib.real_count(c) and lib.indices(c, split)]
        procedural = [c for c in lib.categories(split, heavy) if not lib.real_count(c)]
        if not real and not procedural and kind in TASK_NEEDS[task]:
            missing.append(kind)
        parts.append(f"{kind}: catalogue {', '.join(real) or '-'}; procedural {', '.join(procedural) or '-'}")
    if missing:
        raise ValueError(f"{task} on {split} needs {' and '.join(missing)} categories, and the catalogue has "
                         f"none in this split{' (with --no-procedural)' if not spec['procedural'] else ''}; "
                         f"usable entries: {spec['entries']}")
    return f"{split}, catalogue {spec['digest'][:12]}: " + " | ".join(parts)
