"""``manifest.json`` of a split directory: read, merge shard summaries, write atomically.

Each finished shard carries its own summary (attribute ``summary_json``: counts and
seconds); the manifest is the sum of the summaries of the shards on disk plus run-level
facts (config, seeds, wall-clock rates) that the generator passes in.  Rebuilding it after
every shard keeps it consistent with the files, also after a crash and a resume.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from . import schema


def read_manifest(split_dir, missing_ok: bool = False) -> dict | None:
    """The parsed ``<split_dir>/manifest.json``; None if absent and ``missing_ok``."""
    path = Path(split_dir) / schema.MANIFEST_NAME
    if not path.exists():
        if missing_ok:
            return None
        raise FileNotFoundError(f"no {schema.MANIFEST_NAME} in {split_dir}")
    with open(path) as fh:
        return json.load(fh)


def write_manifest(split_dir, manifest: dict) -> Path:
    """Write ``manifest`` as ``<split_dir>/manifest.json`` via a temporary file + rename."""
    path = Path(split_dir) / schema.MANIFEST_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as fh:
        json.dump(manifest, fh, indent=2, sort_keys=True)
        fh.write("\n")
    os.replace(tmp, path)
    return path


def merge_counts(total: dict, part: dict) -> dict:
    """Add ``part`` into ``total`` in place: numbers are summed, dicts merged recursively,
    anything else (strings, lists) keeps the first value seen.  Returns ``total``."""
    for key, value in part.items():
        if isinstance(value, dict):
            merge_counts(total.setdefault(key, {}), value)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            total[key] = total.get(key, 0) + value
        else:
            total.setdefault(key, value)
    return total


def shard_summaries(split_dir) -> dict[str, dict]:
    """``{shard file name: summary dict}`` of the finished shards in ``split_dir``."""
    import h5py

    out = {}
    for path in sorted(Path(split_dir).glob(schema.SHARD_GLOB)):
        with h5py.File(path, "r") as h5:
            out[path.name] = json.loads(h5.attrs.get("summary_json", "{}"))
    return out


def summarize_split(split_dir) -> dict:
    """Sum of the summaries of all finished shards in ``split_dir`` (see :func:`merge_counts`)."""
    total: dict = {}
    for summary in shard_summaries(split_dir).values():
        merge_counts(total, summary)
    return total


#: Manifest keys that describe a split's trials themselves; the rest (``runs``,
#: ``seconds``, ``cost_per_trial_s``, rates, ``name_workers``) describe how long making them took.
DATA_KEYS: tuple[str, ...] = (
    "task", "split", "format_version", "generator_version", "config", "complete", "trials", "positives",
    "negatives", "scenes", "scans", "scene_attempts", "steps", "discards", "scene_discards",
    "object_categories", "scene_categories", "num_shards", "shards", "seeds")


def data_differences(recorded: dict, now: dict) -> list[str]:
    """The :data:`DATA_KEYS` where two manifests of a split disagree, [] when they describe
    the same trials (a split regenerated with the same command and seed: generation is
    deterministic, so only the timings may differ)."""
    return [key for key in DATA_KEYS if _data_value(recorded, key) != _data_value(now, key)]


def _data_value(manifest: dict, key: str):
    """``manifest[key]``; a manifest written before ``complete`` existed was written once,
    finished, so its missing ``complete`` reads as True (as every reader takes it)."""
    return manifest.get(key, True) if key == "complete" else manifest.get(key)


def part_of(recorded: dict, now: dict) -> bool:
    """``now`` holds a part of ``recorded``'s trials: the same generation config, fewer
    trials, and every shard of ``now`` is one of ``recorded``'s with the same seed (a split
    being made again, shard by shard, from the same command)."""
    shards = set(now.get("shards") or ())
    seeds_then = (recorded.get("seeds") or {}).get("shards") or {}
    seeds_now = (now.get("seeds") or {}).get("shards") or {}
    return (now.get("config") == recorded.get("config") and now.get("trials", 0) < recorded.get("trials", 0)
            and shards <= set(recorded.get("shards") or ())
            and all(seeds_now.get(s) == seeds_then.get(s) for s in shards))
