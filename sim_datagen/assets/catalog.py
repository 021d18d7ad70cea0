"""Point the library at real data: a folder to scan or a small YAML catalogue.

YAML (paths relative to the file)::

    assets:
      - {path: partnet/45135}                          # PartNet-Mobility folder, category from meta.json
      - {path: shapenet/03797390/1a97f3c83016abca21d0de04f408950f}   # ShapeNet model, category from synset
      - {path: my/kettle.obj, category: kettle, up: y, size: 0.22}    # any mesh / URDF file
    folders: [more_data]                              # scanned like a folder argument

A scanned folder yields PartNet-Mobility model folders (``mobility.urdf``), ShapeNet model
folders (``models/model_normalized.obj``) and URDF/mesh files inside a folder named after
a category (``mug/cup1.obj``).  Entries are sorted by path, so index i is stable.
Options per entry: ``format`` (partnet | shapenet | file; default: detected), ``category``,
``up`` (z, y, -y, x, -z), ``front`` (+x, -x, +y, -y), ``size`` (largest side, m),
``keep_units`` (true: no rescaling), ``density`` (items, kg/m^3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from o2o_core.categories import ALL_CATEGORIES, check_category

from .loaders.generic_file import MESH_SUFFIXES
from .loaders.partnet_mobility import is_partnet_folder, read_category
from .loaders.shapenet import SYNSETS, is_shapenet_folder

FORMATS = ("partnet", "shapenet", "file")
OPTION_KEYS = ("up", "front", "size", "keep_units")


@dataclass(frozen=True)
class CatalogEntry:
    category: str
    format: str
    path: Path
    options: tuple = ()          # sorted (key, value) pairs


@dataclass
class Catalog:
    """Real assets per category (index i = ``entries[category][i]``)."""

    entries: dict[str, list[CatalogEntry]] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)     # what a folder scan could not use, and why

    def add(self, entry: CatalogEntry) -> None:
        self.entries.setdefault(entry.category, []).append(entry)

    def finish(self) -> "Catalog":
        for cat in self.entries:
            self.entries[cat] = sorted(set(self.entries[cat]), key=lambda e: str(e.path))
        return self

    def load(self, category: str, index: int, seed: int, cache_dir):
        """Build the asset of entry ``index`` of ``category``."""
        from .asset import _default_cache_dir
        from .loaders import load_file, load_partnet, load_shapenet
        entry = self.entries[category][index]
        cache_dir = Path(cache_dir) if cache_dir is not None else _default_cache_dir()
        opts = dict(entry.options)
        density = opts.pop("density", None)
        if entry.format == "partnet":
            asset = load_partnet(entry.path, index, seed, cache_dir, category=category, **opts)
        elif entry.format == "shapenet":
            asset = load_shapenet(entry.path, index, seed, cache_dir, category=category,
                                  size=opts.get("size"))
        else:
            asset = load_file(entry.path, category, index, seed, cache_dir, **opts)
        if density is not None and asset.kind == "item":
            asset.density = float(density)
        return asset


def _detect(path: Path) -> str:
    if path.is_dir() and is_partnet_folder(path):
        return "partnet"
    if path.is_dir() and is_shapenet_folder(path):
        return "shapenet"
    if path.is_file():
        return "file"
    raise ValueError(f"{path}: not a PartNet-Mobility folder, ShapeNet model folder or file")


def _entry(path: Path, category: str | None, fmt: str | None, options: dict) -> CatalogEntry:
    fmt = fmt or _detect(path)
    if fmt not in FORMATS:
        raise ValueError(f"{path}: format must be one of {FORMATS}, got {fmt!r}")
    if category is None:
        if fmt == "partnet":
            category = read_category(path)
        elif fmt == "shapenet":
            category = SYNSETS.get(path.parent.name)
        elif path.parent.name in ALL_CATEGORIES:
            category = path.parent.name
    if category is None:
        raise ValueError(f"{path}: no category given and none can be inferred")
    unknown = set(options) - set(OPTION_KEYS) - {"density"}
    if unknown:
        raise ValueError(f"{path}: unknown catalogue options {sorted(unknown)}")
    return CatalogEntry(check_category(category), fmt, path.resolve(), tuple(sorted(options.items())))


def scan_folder(folder, catalog: Catalog | None = None) -> Catalog:
    """Find usable real data under ``folder`` (see module doc)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"catalogue folder not found: {folder}")
    catalog = catalog or Catalog()
    stack = [folder]
    while stack:
        d = stack.pop()
        try:
            if is_partnet_folder(d) or is_shapenet_folder(d):
                catalog.add(_entry(d, None, None, {}))
                continue
        except ValueError as exc:
            catalog.skipped.append(str(exc))
            continue
        for child in sorted(d.iterdir()):
            if child.is_dir():
                stack.append(child)
            elif child.suffix.lower() in MESH_SUFFIXES + (".urdf",) and d.name in ALL_CATEGORIES:
                catalog.add(_entry(child, d.name, "file", {}))
    return catalog.finish()


def load_catalog(source) -> Catalog:
    """A :class:`Catalog` from a YAML file or a folder to scan."""
    source = Path(source)
    if source.is_dir():
        return scan_folder(source)
    if not source.is_file():
        raise FileNotFoundError(f"catalogue not found: {source}")
    import yaml
    data = yaml.safe_load(source.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping with 'assets' and/or 'folders'")
    base = source.parent
    catalog = Catalog()
    for item in data.get("assets", []) or []:
        if not isinstance(item, dict) or "path" not in item:
            raise ValueError(f"{source}: every asset needs a 'path', got {item!r}")
        item = dict(item)
        path = (base / item.pop("path")).resolve()
        if not path.exists():
            raise FileNotFoundError(f"{source}: {path} does not exist")
        catalog.add(_entry(path, item.pop("category", None), item.pop("format", None), item))
    for folder in data.get("folders", []) or []:
        scan_folder(base / folder, catalog)
    return catalog.finish()
