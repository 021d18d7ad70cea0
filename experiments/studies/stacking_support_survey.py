"""What stacking's support check rejects, on a split generated without it.

    o2o datagen --task stacking --split test_cat --trials 3000 --workers 2 --seed 3 --points 1024 \\
        --object-points 256 --trials-per-scene 10 --out DIR --env-config '{"require_support": false}'
    python -m experiments.studies.stacking_support_survey DIR/stacking/test_cat [MORE SPLIT DIRS]
    python -m experiments.studies.stacking_support_survey --report experiments/records/eval/stacking.json.gz \
        --manifests experiments/records/data-eval/stacking

Every scene of the split is rebuilt from its seed (scan meta ``scene_seed_in_shard``) with
the default environment, the check on (``sim_datagen.envs.stacking``), and set beside what
its own trials say: a scene whose trials at least 10 cm from the stack (``FAR``) mostly
succeed (at least two of them, half or more positive) holds free positives.  Prints the
counts of (free positives, the rule's verdict) and one line per rejected or free scene:
scene and acting categories, the scene object's stacked height (m) and tilt (deg), the far
trials' labels and the trials' failure reasons.

``--report``: no simulation; the scenes of an ``o2o eval`` stacking report whose far trials
(offset band ">= 10 cm") hold free positives by the same rule, and the positives they hold,
per evaluation split (scenes told apart as in ``experiments.reference_protocol``).
"""

from __future__ import annotations

import argparse
import collections
import json
import sys

import numpy as np

FAR = 0.10


def _scenes(ds) -> dict[tuple[int, int], list[int]]:
    """{(shard, scan row): [trial indices]} of a TrialDataset."""
    out: dict[tuple[int, int], list[int]] = collections.defaultdict(list)
    for i in range(len(ds)):
        out[(int(ds.shard_index[i]), int(ds.scan_index[i]))].append(i)
    return out


def survey(split_dir: str) -> list[dict]:
    """One row per scene of ``split_dir``: free (bool), verdict ("kept" or the discard reason),
    categories, stacked height and tilt, far labels, reasons."""
    from o2o_core.data import TrialDataset
    from o2o_core.geometry.rotations import quat_wxyz_to_matrix
    from sim_datagen.assets import AssetLibrary
    from sim_datagen.envs import make_env

    ds = TrialDataset(split_dir)
    split = ds.manifest()["split"]
    env = make_env("stacking", AssetLibrary())
    rows = []
    for key, trials in _scenes(ds).items():
        meta = ds.read_scan(*key)["meta"]
        meta = json.loads(meta) if isinstance(meta, (str, bytes)) else meta
        metas = [ds.trial_meta(i) for i in trials]
        labels = ds.labels[trials]
        far = labels[np.array([m["stack_offset"] >= FAR for m in metas])]
        built = env._build_timed(int(meta["scene_seed_in_shard"]), split, {})
        pose = meta["scene_pose"]
        up = float(np.clip(quat_wxyz_to_matrix(pose["q"])[2, 2], -1.0, 1.0))
        rows.append({"free": _free(far), "verdict": built.reason if not built else "kept",
                     "scene": meta["scene_category"], "acting": meta["acting_category"],
                     "z": round(pose["p"][2], 4), "tilt_deg": round(float(np.degrees(np.arccos(up))), 1),
                     "far_labels": far.tolist(),
                     "reasons": dict(collections.Counter(m.get("reason") for m in metas))})
    return rows


def _free(far) -> bool:
    return len(far) >= 2 and float(np.mean(far)) >= 0.5


def report_free_scenes(report_path: str, manifests: str | None) -> list[str]:
    """One line per evaluation split of a stacking report: scenes, those with free positives
    and the positives they hold."""
    from pathlib import Path

    from experiments.reference_protocol import trial_scenes, trials_per_scene_of
    from o2o_core.evaluation.by_category import stack_offset_band
    from o2o_core.evaluation.report import read_report

    report = read_report(report_path)
    far_band = stack_offset_band(FAR)
    lines = []
    for split, block in report["splits"].items():
        per_scene = None
        if manifests:
            per_scene = trials_per_scene_of(json.loads((Path(manifests) / split / "manifest.json").read_text()))
        scene_of = trial_scenes(report, split, per_scene)
        per = report["runs"][0]["per_trial"][split]
        label_of = dict(zip(per["trial"], per["label"]))
        band_of = dict(zip(block["categories"]["trial"], block["categories"]["stack_offset"]))
        trials: dict[int, list[int]] = collections.defaultdict(list)
        for t, scene in scene_of.items():
            trials[scene].append(t)
        free = [ts for ts in trials.values() if _free([label_of[t] for t in ts if band_of[t] == far_band])]
        lines.append(f"{split}: {len(trials)} scenes, {len(free)} with free positives, holding "
                     f"{sum(label_of[t] for ts in free for t in ts)} of {sum(label_of.values())} positives")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("splits", nargs="*", help="stacking split directories (shards + manifest)")
    parser.add_argument("--report", help="an o2o eval stacking report instead (no simulation)")
    parser.add_argument("--manifests", help="with --report: the evaluation splits' <split>/manifest.json")
    args = parser.parse_args(argv)
    if args.report:
        print("\n".join(report_free_scenes(args.report, args.manifests)))
        return 0
    if not args.splits:
        parser.error("give split directories or --report")
    rows = [row for split_dir in args.splits for row in survey(split_dir)]
    counts = collections.Counter((row["free"], row["verdict"]) for row in rows)
    print(f"{len(rows)} scenes; (free positives, verdict): "
          + ", ".join(f"({free}, {verdict}) {n}" for (free, verdict), n in sorted(counts.items())))
    for row in rows:
        if row["free"] or row["verdict"] != "kept":
            print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
