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

**Splits.** A real asset follows the procedural assets' rule
(:func:`o2o_core.categories.shape_split`): an entry of a test category (bucket, dispenser,
jar, kettle, microwave, safe) is ``test_cat``; inside a training category a hash decides,
about 25 % ``train_cat_test_shape`` and 75 % ``train_cat_train_shape``.  The hashed key of
a real entry is its *content* (:meth:`CatalogEntry.shape_key`, from the sha256 of the files
it reads), not its position: adding, removing or moving files never moves another entry
to another split, and the same file is in the same split in every catalogue.

**Digest.** :func:`catalog_digest` is the sha256 over every entry (category, format,
options, content digest) in index order: two catalogues with the same digest give the
same assets at the same indices, wherever their files lie.

**Problems.** ``load_catalog(source, lenient=True)`` records an entry it cannot use (a
missing file, no category, an unknown option) in ``Catalog.skipped`` (path and reason)
instead of raising; a folder scan always does.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from o2o_core.categories import ALL_CATEGORIES, check_category, shape_split

from .loaders.generic_file import MESH_SUFFIXES
from .loaders.partnet_mobility import is_partnet_folder, read_category
from .loaders.shapenet import SYNSETS, is_shapenet_folder

FORMATS = ("partnet", "shapenet", "file")
OPTION_KEYS = ("up", "front", "size", "keep_units")


class Skipped(NamedTuple):
    """A catalogue entry that cannot be used: its path and why."""

    path: str
    reason: str

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"


_DIGESTS: dict[tuple, str] = {}     # (path, size, mtime_ns) -> sha256, per process


def _file_sha256(path: Path) -> str:
    stat = path.stat()
    key = (str(path), stat.st_size, stat.st_mtime_ns)
    if key not in _DIGESTS:
        from .loaders.coacd_cache import file_digest
        _DIGESTS[key] = file_digest(path)
    return _DIGESTS[key]


def _entry_files(entry: CatalogEntry) -> list[tuple[str, Path]]:
    """(name, path) of every file an entry reads: a folder's files, a file, a URDF's meshes."""
    if entry.path.is_dir():
        return [(str(p.relative_to(entry.path)), p) for p in sorted(entry.path.rglob("*")) if p.is_file()]
    files = [(entry.path.name, entry.path)]
    if entry.path.suffix.lower() == ".urdf":
        from .loaders.urdf_model import parse_urdf
        try:
            model = parse_urdf(entry.path)
        except (ValueError, OSError):       # a broken URDF: its bytes alone (loading it fails anyway)
            return files
        meshes = {g.mesh_file for geo in model.links.values() for kind in geo.values() for g in kind
                  if g.mesh_file is not None and g.mesh_file.is_file()}
        files += [(str(m.relative_to(entry.path.parent)) if m.is_relative_to(entry.path.parent) else m.name, m)
                  for m in sorted(meshes)]
    return files


@dataclass(frozen=True)
class CatalogEntry:
    category: str
    format: str
    path: Path
    options: tuple = ()          # sorted (key, value) pairs

    def content_digest(self) -> str:
        """sha256 over the names and bytes of every file the entry reads (see module doc)."""
        h = hashlib.sha256()
        for name, path in _entry_files(self):
            h.update(f"{name}\0{_file_sha256(path)}\0".encode())
        return h.hexdigest()

    def shape_key(self) -> int:
        """The integer :func:`~o2o_core.categories.shape_split` hashes for this entry (60 bits
        of its content digest)."""
        return int(self.content_digest()[:15], 16)

    def split(self) -> str:
        """The data split of this entry (module doc, **Splits**)."""
        return shape_split(self.category, self.shape_key())


@dataclass
class Catalog:
    """Real assets per category (index i = ``entries[category][i]``)."""

    entries: dict[str, list[CatalogEntry]] = field(default_factory=dict)
    skipped: list[Skipped] = field(default_factory=list)    # what could not be used, and why

    def add(self, entry: CatalogEntry) -> None:
        self.entries.setdefault(entry.category, []).append(entry)

    def finish(self) -> Catalog:
        for cat in self.entries:
            self.entries[cat] = sorted(set(self.entries[cat]), key=lambda e: str(e.path))
        return self

    def split_of(self, category: str, index: int) -> str:
        """Split of entry ``index`` of ``category``."""
        return self.entries[category][index].split()

    def without(self, drop) -> Catalog:
        """A copy without the entries in ``drop`` (a set of CatalogEntry); indices close up."""
        out = Catalog(skipped=list(self.skipped))
        for cat, entries in self.entries.items():
            kept = [e for e in entries if e not in drop]
            if kept:
                out.entries[cat] = kept
        return out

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
        asset.shape_key = entry.shape_key()
        return asset


def catalog_digest(catalog: Catalog) -> str:
    """sha256 of what a catalogue serves (module doc, **Digest**); skipped entries do not count."""
    h = hashlib.sha256(b"o2o-catalog/1\0")
    for cat in sorted(catalog.entries):
        for entry in catalog.entries[cat]:
            h.update(repr((cat, entry.format, entry.options, entry.content_digest())).encode())
    return h.hexdigest()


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
        except (ValueError, OSError) as exc:
            catalog.skipped.append(_skipped(d, exc))
            continue
        for child in sorted(d.iterdir()):
            if child.is_dir():
                stack.append(child)
            elif child.suffix.lower() in MESH_SUFFIXES + (".urdf",) and d.name in ALL_CATEGORIES:
                catalog.add(_entry(child, d.name, "file", {}))
    return catalog.finish()


def _skipped(path, exc: Exception) -> Skipped:
    reason = str(exc)
    prefix = f"{path}: "
    return Skipped(str(path), reason[len(prefix):] if reason.startswith(prefix) else reason)


def load_catalog(source, lenient: bool = False) -> Catalog:
    """A :class:`Catalog` from a YAML file or a folder to scan.

    ``lenient``: a YAML entry that cannot be used goes to ``Catalog.skipped`` instead of
    raising (a file that is not a readable catalogue still raises).
    """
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
        where = item.get("path", "?") if isinstance(item, dict) else "?"
        try:
            if not isinstance(item, dict) or "path" not in item:
                raise ValueError(f"{source}: every asset needs a 'path', got {item!r}")
            item = dict(item)
            path = (base / item.pop("path")).resolve()
            if not path.exists():
                raise FileNotFoundError(f"{source}: {path} does not exist")
            catalog.add(_entry(path, item.pop("category", None), item.pop("format", None), item))
        except (ValueError, OSError) as exc:
            if not lenient:
                raise
            catalog.skipped.append(_skipped(source, exc)._replace(path=str((base / str(where)).resolve())))
    for folder in data.get("folders", []) or []:
        try:
            scan_folder(base / folder, catalog)
        except (ValueError, OSError) as exc:
            if not lenient:
                raise
            catalog.skipped.append(_skipped(base / folder, exc))
    return catalog.finish()
