"""``o2o assets``: look at, export and time the asset library.

    o2o assets gallery --category mug --count 8 --out mugs.png
    o2o assets gallery --category cabinet,table --count 4 --out furniture.png
    o2o assets export  --category cabinet --index 3 --out DIR
    o2o assets bench   [--count 20] [--out bench.json]
    o2o assets prepare --catalog DIR_OR_YAML [--cache-dir C]   # offline: decompose + write URDFs once
    o2o assets check   [--count 12] [--category C]             # physics sanity sweep
"""

from __future__ import annotations

import argparse


def _categories(text: str) -> list[str]:
    from o2o_core.categories import check_category
    cats = [c.strip() for c in text.split(",") if c.strip()]
    if not cats:
        raise ValueError("--category needs at least one category name")
    return [check_category(c) for c in cats]


def _library(args):
    from sim_datagen.assets import AssetLibrary
    return AssetLibrary(cache_dir=getattr(args, "cache_dir", None), catalog=getattr(args, "catalog", None))


def _gallery(args) -> int:
    from tqdm import tqdm

    from sim_datagen.assets.gallery import gallery
    if args.count < 1:
        raise ValueError(f"--count must be >= 1, got {args.count}")
    lib = _library(args)
    cats = _categories(args.category)
    todo = [(c, args.start + i) for c in cats for i in range(args.count)]
    assets = [lib.get(c, i, args.seed) for c, i in tqdm(todo, desc="generate", disable=args.quiet)]
    image = gallery(assets, columns=args.columns or min(args.count, 6), tile=args.tile,
                    title=args.title or ", ".join(cats))
    from pathlib import Path
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    image.save(args.out)
    print(f"wrote {args.out} ({len(assets)} assets)")
    return 0


def _export(args) -> int:
    from sim_datagen.assets.export import export_asset
    (category,) = _categories(args.category)
    folder = export_asset(_library(args).get(category, args.index, args.seed), args.out)
    print(f"wrote {folder}")
    return 0


def _bench(args) -> int:
    import json

    from sim_datagen.assets.bench import run_bench
    cats = _categories(args.category) if args.category else None
    result = run_bench(args.count, cats, progress=not args.quiet)
    for c, ms in result["median_ms"].items():
        print(f"{c:16s} median {ms:7.2f} ms   p90 {result['p90_ms'][c]:7.2f} ms")
    print(f"items: median {result['median_ms_items']} ms; articulated: median {result['median_ms_articulated']} ms")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(result, fh, indent=2, sort_keys=True)
    return 0


def _prepare(args) -> int:
    """Load every catalogue entry once: coacd decompositions and collision URDFs get cached."""
    from tqdm import tqdm
    lib = _library(args)
    todo = [(c, i) for c, entries in sorted(lib.catalog.entries.items()) for i in range(len(entries))]
    if not todo:
        raise ValueError(f"no usable assets in {args.catalog}; skipped: {lib.catalog.skipped}")
    for category, index in tqdm(todo, desc="prepare", disable=args.quiet):
        asset = lib.get(category, index)
        if asset.kind == "articulated":
            _ = asset.urdf_collision_only_path  # reading it writes and caches the URDF
    for reason in lib.catalog.skipped:
        print(f"skipped: {reason}")
    print(f"prepared {len(todo)} assets")
    return 0


def _check(args) -> int:
    """Physics sanity over ``count`` instances per category; exit 1 if any fails."""
    from tqdm import tqdm

    from o2o_core.categories import ALL_CATEGORIES, is_heavy
    from sim_datagen.physics.sanity import item_settles, joints_open_close
    if args.count < 1:
        raise ValueError(f"--count must be >= 1, got {args.count}")
    lib = _library(args)
    cats = _categories(args.category) if args.category else list(ALL_CATEGORIES)
    failures, joints, items = [], 0, 0
    for c, i in tqdm([(c, i) for c in cats for i in range(args.count)], desc="check", disable=args.quiet):
        asset = lib.get(c, i, args.seed)
        if is_heavy(c):
            joints += sum(p.joint is not None for p in asset.parts)
            failures += [f"{asset.name}: {r}" for r in joints_open_close(asset)]
        else:
            items += 1
            reason = item_settles(asset)
            if reason:
                failures.append(f"{asset.name}: {reason}")
    for f in failures:
        print(f)
    print(f"checked {items} items and {joints} joints of {len(cats) * args.count - items} articulated "
          f"assets: {len(failures)} failures")
    return 1 if failures else 0


def register(subparsers) -> None:
    parser = subparsers.add_parser("assets", help="look at, export and time the asset library",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="assets_command", metavar="ACTION", required=True)

    def common(p):
        p.add_argument("--seed", type=int, default=0, help="instance seed (default 0)")
        p.add_argument("--catalog", default=None, help="YAML catalogue or folder of real data")
        p.add_argument("--cache-dir", default=None, help="where URDFs / decompositions are cached")

    g = sub.add_parser("gallery", help="render instances of categories into one PNG grid")
    g.add_argument("--category", required=True, help="category or comma-separated categories")
    g.add_argument("--count", type=int, default=8, help="instances per category")
    g.add_argument("--start", type=int, default=0, help="first instance index")
    g.add_argument("--out", required=True, help="output PNG")
    g.add_argument("--columns", type=int, default=0, help="grid columns (default: min(count, 6))")
    g.add_argument("--tile", type=int, default=220, help="pixels per tile")
    g.add_argument("--title", default=None)
    g.add_argument("--quiet", action="store_true")
    common(g)
    g.set_defaults(func=_gallery)

    e = sub.add_parser("export", help="write one instance's meshes / URDF / asset.json")
    e.add_argument("--category", required=True)
    e.add_argument("--index", type=int, required=True)
    e.add_argument("--out", required=True, help="output folder (a sub-folder per asset)")
    common(e)
    e.set_defaults(func=_export)

    b = sub.add_parser("bench", help="median generation time per instance and category")
    b.add_argument("--count", type=int, default=20, help="instances per category")
    b.add_argument("--category", default=None, help="only these categories (comma-separated)")
    b.add_argument("--out", default=None, help="also write the numbers as JSON")
    b.add_argument("--quiet", action="store_true")
    b.set_defaults(func=_bench)
    r = sub.add_parser("prepare", help="offline: convex-decompose and cache every catalogue asset")
    r.add_argument("--catalog", required=True, help="YAML catalogue or folder of real data")
    r.add_argument("--cache-dir", default=None, help="where decompositions / URDFs are cached")
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(func=_prepare)
    k = sub.add_parser("check", help="physics sanity sweep: items settle, joints open and close")
    k.add_argument("--count", type=int, default=12, help="instances per category")
    k.add_argument("--category", default=None, help="only these categories (comma-separated)")
    k.add_argument("--quiet", action="store_true")
    common(k)
    k.set_defaults(func=_check)
    parser.set_defaults(func=lambda args: parser.print_help() or 2)
