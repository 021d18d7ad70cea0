"""Stacking's AP on the reference code's protocol, from an ``o2o eval`` report.

    python -m experiments.reference_protocol experiments/records/eval/stacking.json.gz \\
        --manifests experiments/records/data-eval/stacking

The paper's stacking numbers come from two trials per scene: the constructed stack (the
acting object where it stood when the scene object was dropped on it; the reference code
counted it a positive without simulating it) and one uniformly random ground point
(simulated).  Our evaluation instead scores every sampled trial, half of which are drawn
near the stack (``sim_datagen.envs.stacking``), so its AP answers another question.  This
module picks, per scene, the two trials of the reference protocol out of the trials a report
holds and computes every method's AP on them:

- **the stacked trial**: the scene's trial nearest the stack.  Where the report records each
  trial's exact query offset (``splits[split]["stacking"]["offset_m"]``, ``o2o eval`` from
  now on), the trial of least offset, if under ``STACKED_WITHIN`` (2 cm); where it holds only
  the offset bands (``categories["stack_offset"]``, reports written before), a trial drawn
  at random among the scene's "0-2 cm" trials.  That is the proxy: no trial sits exactly at
  the stack (trials are drawn from scan points).  Its label is, as in the reference,
  positive (``stacked_label="positive"``, the default: the scene was built around a stack
  there), or the one our simulation gave that trial a few millimetres off
  (``"recorded"``; on the narrow tops of the held-out categories it often fails).
- **the ground trial**: a trial drawn at random among the scene's trials at least
  ``GROUND_FROM`` (10 cm) from the stack.  Our query points mix a uniform draw on the ground
  square (1.5 m side) with a Gaussian of sigma 2 cm around the stack; a Gaussian draw lies
  beyond 10 cm with probability exp(-12.5) (about 4e-6), a uniform draw within 10 cm with
  about 1.4 %, so these trials are the uniform draws, less the few that fell near the stack.

A scene without either trial is left out (counted).  Scenes are told apart by the report's
``splits[split]["stacking"]["scan"]`` where recorded; older reports hold trial indices only,
and the caller passes ``trials_per_scene``: exact when the split's manifest says every scan
holds that many trials (``trials == scans x trials_per_scene``; the generator writes a
scene's trials back to back, so trial ``i`` is scene ``i // trials_per_scene``;
:func:`trials_per_scene_of`), checked against the scene and acting categories, which must
not change within a scene.

Intervals: a paired bootstrap over scenes (a drawn scene brings both its trials; every
method sees the same draws), seeded; AP as fractions, margins and their intervals in points.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from o2o_core.data.splits import EVAL_SPLITS
from o2o_core.evaluation.by_category import stack_offset_band
from o2o_core.evaluation.metrics import average_precision, resampled_average_precision
from o2o_core.evaluation.report import read_report
from o2o_core.methods import METHODS

#: The stacked trial lies within this distance (m) of the stack (the first offset band).
STACKED_WITHIN = 0.02
#: Ground trials lie at least this far (m) from the stack (the last, open offset band).
GROUND_FROM = 0.10
DRAWS = 1000
LEVEL = 0.95


def trials_per_scene_of(manifest: dict) -> int | None:
    """The trials every scan of a split holds, from its manifest (``config.trials_per_scene``),
    when ``trials == scans x trials_per_scene`` (every scan full); None otherwise."""
    per = (manifest.get("config") or {}).get("trials_per_scene")
    if per and manifest.get("scans") and manifest.get("trials") == manifest["scans"] * per:
        return int(per)
    return None


def trial_scenes(report: dict, split: str, trials_per_scene: int | None = None) -> dict[int, int]:
    """{trial index: scene number} of ``split``: recorded scans, else ``trial // trials_per_scene``
    (checked: a scene's trials share their scene and acting categories); ValueError without
    either."""
    block = report["splits"][split]
    recorded = block.get("stacking") or {}
    if "scan" in recorded:
        return dict(zip(recorded["trial"], recorded["scan"]))
    if not trials_per_scene:
        raise ValueError(f"{split}: the report records no scan per trial; pass trials_per_scene "
                         "(the split manifest's, where every scan holds that many trials)")
    cats = block.get("categories") or {}
    scenes = {int(t): int(t) // int(trials_per_scene) for t in cats.get("trial", ())}
    seen: dict[int, tuple] = {}
    for t, scene_cat, object_cat in zip(cats.get("trial", ()), cats.get("scene", ()), cats.get("object", ())):
        if seen.setdefault(scenes[t], (scene_cat, object_cat)) != (scene_cat, object_cat):
            raise ValueError(f"{split}: trials of scene {scenes[t]} (trial // {trials_per_scene}) differ in "
                             "their categories; trials_per_scene does not match the split")
    return scenes


def _offsets(report: dict, split: str) -> tuple[dict[int, float] | None, dict[int, str]]:
    """({trial: offset m} or None, {trial: offset band}) of ``split``."""
    block = report["splits"][split]
    recorded = block.get("stacking") or {}
    exact = dict(zip(recorded["trial"], recorded["offset_m"])) if "offset_m" in recorded else None
    cats = block.get("categories") or {}
    if exact is not None:
        return exact, {t: stack_offset_band(x) for t, x in exact.items()}
    if "stack_offset" not in cats:
        raise ValueError(f"{split}: the report records neither query offsets nor their bands")
    return None, dict(zip(cats["trial"], cats["stack_offset"]))


def protocol_trials(report: dict, split: str, seed: int = 0,
                    trials_per_scene: int | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """The reference protocol's trials of ``split``.

    Returns (pairs [S, 2] trial indices: stacked, ground; scenes [S] scene numbers; counts:
    ``{"scenes", "used", "no_stacked", "no_ground", "proxy"}`` with proxy "offset" or "band").
    The random choices come from ``numpy.random.default_rng([seed, 0])``, scene by scene in
    scene order.
    """
    scene_of = trial_scenes(report, split, trials_per_scene)
    exact, band = _offsets(report, split)
    near, far = stack_offset_band(0.0), stack_offset_band(GROUND_FROM)
    by_scene: dict[int, list[int]] = {}
    for t in sorted(scene_of):
        by_scene.setdefault(scene_of[t], []).append(t)
    rng = np.random.default_rng([seed, 0])
    pairs, scenes, no_stacked, no_ground = [], [], 0, 0
    for scene in sorted(by_scene):
        trials = by_scene[scene]
        if exact is not None:
            nearest = min(trials, key=lambda t: (exact[t], t))
            stacked = [nearest] if exact[nearest] < STACKED_WITHIN else []
        else:
            stacked = [t for t in trials if band[t] == near]
        ground = [t for t in trials if band[t] == far and (exact is None or exact[t] >= GROUND_FROM)]
        pick_stacked = int(rng.choice(stacked)) if stacked else None
        pick_ground = int(rng.choice(ground)) if ground else None
        no_stacked += pick_stacked is None
        no_ground += pick_ground is None
        if pick_stacked is not None and pick_ground is not None:
            pairs.append((pick_stacked, pick_ground))
            scenes.append(scene)
    counts = {"scenes": len(by_scene), "used": len(pairs), "no_stacked": no_stacked, "no_ground": no_ground,
              "proxy": "offset" if exact is not None else "band"}
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2), np.asarray(scenes, dtype=np.int64), counts


def _scene_counts(scenes: int, draws: int, seed: int) -> np.ndarray:
    """[draws, scenes] how often each bootstrap draw picked each scene."""
    rng = np.random.default_rng([seed, 1])
    return np.stack([np.bincount(rng.integers(0, scenes, scenes), minlength=scenes) for _ in range(draws)])


def _interval(values: np.ndarray, digits: int) -> list | None:
    values = np.asarray(values, dtype=np.float64)
    if not np.isfinite(values).any():
        return None
    tail = 100 * (1 - LEVEL) / 2
    return [round(float(v), digits) for v in np.nanpercentile(values, [tail, 100 - tail])]


def _method_runs(report: dict) -> dict[str, dict]:
    """{method: report run} in the tables' method order (a method scored twice: the first)."""
    runs: dict[str, dict] = {}
    for run in report["runs"]:
        runs.setdefault(run["method"], run)
    order = [m for m in METHODS if m in runs] + sorted(m for m in runs if m not in METHODS)
    return {m: runs[m] for m in order}


def reference_protocol_ap(report: dict, split: str, seed: int = 0, trials_per_scene: int | None = None,
                          stacked_label: str = "positive", draws: int = DRAWS) -> dict:
    """Every method's AP on the reference protocol's trials of ``split`` (see the module).

    Args:
        report: an ``o2o eval`` stacking report (``o2o_core.evaluation.report.read_report``)
            whose runs hold per-trial scores.
        seed: picks the trials (:func:`protocol_trials`) and the bootstrap draws.
        trials_per_scene: for reports that record no scan per trial (:func:`trial_scenes`).
        stacked_label: "positive" (the reference's: the constructed stack counts as a
            success) or "recorded" (the simulated label of the stacked trial).
    Returns:
        ``{"split", "seed", "stacked_label", "proxy", "scenes", "used", "no_stacked",
        "no_ground", "trials" (2 x used), "positives", "stacked_positives",
        "ground_positives", "methods": {method: {"ap", "interval"}}, "ours_vs_best_other":
        {"method", "ours_ap", "other_ap", "margin_points", "interval_points"} or None}``;
        AP fractions (6 decimals), intervals the 95 % bootstrap percentiles over scenes.
    """
    if report.get("task") != "stacking":
        raise ValueError(f"the reference protocol is stacking's; this report is {report.get('task')!r}")
    if stacked_label not in ("recorded", "positive"):
        raise ValueError(f"stacked_label must be 'recorded' or 'positive', got {stacked_label!r}")
    pairs, _scenes, counts = protocol_trials(report, split, seed, trials_per_scene)
    runs = _method_runs(report)
    lead = runs[next(iter(runs))]["per_trial"][split]
    label_of = dict(zip(lead["trial"], lead["label"]))
    labels = np.array([[label_of[s], label_of[g]] for s, g in pairs], dtype=np.int64).reshape(-1, 2)
    stacked_positives = int(labels[:, 0].sum())
    if stacked_label == "positive":
        labels[:, 0] = 1
    flat = labels.reshape(-1)
    scene_counts = _scene_counts(len(pairs), draws, seed) if len(pairs) else np.zeros((draws, 0), np.int64)
    trial_counts = np.repeat(scene_counts, 2, axis=1)          # both trials of a drawn scene
    methods, resampled = {}, {}
    for method, run in runs.items():
        per = run.get("per_trial", {}).get(split)
        if not per:
            raise ValueError(f"{method} has no per-trial scores of {split}")
        score_of = dict(zip(per["trial"], per["score"]))
        if dict(zip(per["trial"], per["label"])) != label_of:
            raise ValueError(f"{method} scored other trials or labels of {split} than {next(iter(runs))}")
        scores = np.array([score_of[int(t)] for t in pairs.reshape(-1)], dtype=np.float64)
        ap = average_precision(scores, flat) if flat.any() else math.nan
        resampled[method] = resampled_average_precision(scores, flat, trial_counts) if len(flat) else \
            np.full(draws, math.nan)
        methods[method] = {"ap": None if math.isnan(ap) else round(float(ap), 6),
                           "interval": _interval(resampled[method], 6)}
    margin = None
    others = [m for m in methods if m != "ours" and methods[m]["ap"] is not None]
    if "ours" in methods and methods["ours"]["ap"] is not None and others:
        best = max(others, key=lambda m: methods[m]["ap"])
        margin = {"method": best, "ours_ap": methods["ours"]["ap"], "other_ap": methods[best]["ap"],
                  "margin_points": round(100 * (methods["ours"]["ap"] - methods[best]["ap"]), 3),
                  "interval_points": _interval(100 * (resampled["ours"] - resampled[best]), 3)}
    return {"split": split, "seed": seed, "stacked_label": stacked_label, **counts, "trials": int(flat.size),
            "positives": int(flat.sum()), "stacked_positives": stacked_positives,
            "ground_positives": int(labels[:, 1].sum()), "methods": methods, "ours_vs_best_other": margin}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.reference_protocol",
                                     description="Stacking's AP on the reference protocol (one stacked and one "
                                                 "random ground trial per scene), per evaluation split, as JSON.")
    parser.add_argument("report", help="o2o eval stacking report (.json or .json.gz)")
    parser.add_argument("--manifests", help="directory of the evaluation splits' <split>/manifest.json, for "
                                            "reports that record no scan per trial")
    parser.add_argument("--trials-per-scene", type=int, help="instead of --manifests")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--draws", type=int, default=DRAWS)
    parser.add_argument("--stacked-label", choices=("positive", "recorded"), default="positive",
                        help="the stacked trial's label: positive, as the reference counted it (default), "
                             "or the one its simulation recorded")
    args = parser.parse_args(argv)
    try:
        report = read_report(args.report)
        out = []
        for split in (s for s in EVAL_SPLITS if s in report["splits"]):
            per_scene = args.trials_per_scene
            if per_scene is None and args.manifests:
                manifest = json.loads((Path(args.manifests) / split / "manifest.json").read_text())
                per_scene = trials_per_scene_of(manifest)
            out.append(reference_protocol_ap(report, split, args.seed, per_scene, args.stacked_label, args.draws))
    except (OSError, ValueError, KeyError) as exc:
        print(f"reference_protocol: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
