"""The summary JSON of ``o2o eval-suggestions`` from its per-scene records (pure; no simulator).

Schema ``o2o-eval-suggestions/1`` (what :func:`summarise` returns; ``o2o eval-suggestions
--out`` writes it, experiments/planner_report.py renders it)::

    {"schema": "o2o-eval-suggestions/1",
     "config": {"tasks", "splits", "scenes", "seed", "top_k", "oracle_draws", "scan_normals",
                "n_points", "object_points", "camera", "env_config", "node_parameters",
                "methods": {name: {"weights": {task: path}, "sha256": {task: hex}}},
                "seed_rule": text},
     "results": {task: {split: {
         "scenes": n,
         "methods": {name: {"kind": "model" | "random" | "heuristic",
                            "success_at_1": R, "success_at_k": R,
                            "ranks": [R for rank 1..k],
                            "mean_suggestions": float,
                            "top1_failures": {reason: scenes whose top pick failed so},
                            "pose_gap_m": {"median", "max"} | null}},
         "oracle": R (+ "draws": N),
         "any_simulated": R,
         "paired": {"A-B": {"success_at_1": {"diff", "ci95"}, "success_at_k": {...}}}}}},
     "run": {"cpu", "workers", "wall_s", "scenes_run", "records", "date",
             "seconds_per_scene": {task: {split: {"mean", "median", "max"}}}}}

R = ``{"rate", "successes", "scenes", "ci95": [lo, hi]}``, the 95 % Wilson interval over
scenes.  success@1: the top suggestion succeeds (a scene with no suggestion counts as a
failure); success@k: any of the first k does; rank r: the r-th suggestion succeeds, over
the scenes that have an r-th one.  A discarded trial (label null) is not a success.
The random method is the first k of the ``oracle_draws`` uniformly random applicable
points (success@1: one random point; success@k: best of k); the oracle: any of all
``oracle_draws`` succeeds; ``any_simulated``: any trial simulated in the scene succeeded
(suggestions, random points and heuristic picks together).  ``paired``: each model method
minus the heuristic and minus random, the mean per-scene difference with a 95 % percentile
bootstrap over scenes (2000 draws, seed 0, the same draws for every pair).  Everything but
``run`` is a pure function of the settings and the records.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from o2o_core.evaluation.metrics import wilson_interval

BOOTSTRAP_DRAWS = 2000
SEED_RULE = ("scene j of (seed, task, split) uses numpy SeedSequence([seed, crc32(task), crc32(split), j, "
             "crc32('o2o-eval-suggestions')]); generation shards use the first four words only, so no "
             "evaluation scene is a scene of a generated split")


def rate(successes: int, scenes: int) -> dict:
    """``{"rate", "successes", "scenes", "ci95"}`` with the 95 % Wilson interval (None rates for 0 scenes)."""
    if scenes == 0:
        return {"rate": None, "successes": 0, "scenes": 0, "ci95": None}
    lo, hi = wilson_interval(int(successes), int(scenes))
    return {"rate": round(successes / scenes, 6), "successes": int(successes), "scenes": int(scenes),
            "ci95": [round(lo, 6), round(hi, 6)]}


def _ok(trial) -> bool:
    return trial.get("label") is True


def method_stats(lists: list, k: int, kind: str) -> dict:
    """Stats of one method from its per-scene suggestion lists (best first)."""
    n = len(lists)
    at1 = sum(bool(s) and _ok(s[0]) for s in lists)
    atk = sum(any(_ok(t) for t in s[:k]) for s in lists)
    ranks = []
    for r in range(k):
        have = [s[r] for s in lists if len(s) > r]
        ranks.append(rate(sum(_ok(t) for t in have), len(have)))
    failures = Counter(s[0]["reason"] if s else "no_suggestion" for s in lists if not (s and _ok(s[0])))
    gaps = [t["pose_gap_m"] for s in lists for t in s[:k] if t.get("pose_gap_m") is not None]
    return {"kind": kind, "success_at_1": rate(at1, n), "success_at_k": rate(atk, n), "ranks": ranks,
            "mean_suggestions": round(float(np.mean([min(len(s), k) for s in lists])), 4) if n else None,
            "top1_failures": dict(sorted(failures.items())),
            "pose_gap_m": ({"median": round(float(np.median(gaps)), 6), "max": round(float(np.max(gaps)), 6)}
                           if gaps else None)}


def paired_difference(a: np.ndarray, b: np.ndarray, draws: int = BOOTSTRAP_DRAWS, seed: int = 0) -> dict:
    """Mean of ``a - b`` [n] (per-scene 0/1 outcomes) and its 95 % percentile bootstrap over scenes."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) == 0:
        return {"diff": None, "ci95": None}
    rng = np.random.default_rng(seed)
    d = a - b
    means = np.array([d[rng.integers(0, len(d), len(d))].mean() for _ in range(int(draws))])
    return {"diff": round(float(d.mean()), 6),
            "ci95": [round(float(np.percentile(means, 2.5)), 6), round(float(np.percentile(means, 97.5)), 6)]}


def split_summary(records: list, method_names: list, k: int, oracle_draws: int) -> dict:
    """The ``results[task][split]`` block from that split's records (scene order)."""
    lists = {name: [r["methods"][name]["suggestions"] for r in records] for name in method_names}
    lists["random"] = [r["random"][:k] for r in records]
    has_heuristic = bool(records) and all(r.get("heuristic") is not None for r in records)
    if has_heuristic:
        lists["heuristic"] = [r["heuristic"] for r in records]
    kinds = {name: "model" for name in method_names} | {"random": "random", "heuristic": "heuristic"}
    methods = {name: method_stats(v, k, kinds[name]) for name, v in lists.items()}
    n = len(records)
    oracle = rate(sum(any(_ok(t) for t in r["random"]) for r in records), n)
    oracle["draws"] = int(oracle_draws)

    def every(r):
        yield from r["random"]
        yield from r.get("heuristic") or []
        for m in r["methods"].values():
            yield from m["suggestions"]

    any_sim = rate(sum(any(_ok(t) for t in every(r)) for r in records), n)
    at1 = {name: np.array([bool(s) and _ok(s[0]) for s in v], float) for name, v in lists.items()}
    atk = {name: np.array([any(_ok(t) for t in s[:k]) for s in v], float) for name, v in lists.items()}
    paired = {}
    for name in method_names:
        for other in ("heuristic", "random"):
            if other in lists:
                paired[f"{name}-{other}"] = {"success_at_1": paired_difference(at1[name], at1[other]),
                                             "success_at_k": paired_difference(atk[name], atk[other])}
    return {"scenes": n, "methods": methods, "oracle": oracle, "any_simulated": any_sim, "paired": paired}


def scene_seconds(records: list) -> dict:
    """``{task: {split: {"mean", "median", "max"}}}`` of the records' total seconds per scene
    (measured when each scene ran; part of ``run``, as timings differ from run to run)."""
    out: dict = {}
    for r in records:
        out.setdefault(r["task"], {}).setdefault(r["split"], []).append(float(r["seconds"]["total"]))
    return {t: {s: {"mean": round(float(np.mean(v)), 3), "median": round(float(np.median(v)), 3),
                    "max": round(float(np.max(v)), 3)} for s, v in splits.items()} for t, splits in out.items()}


def _shown(path) -> str:
    """``path`` relative to the working directory when inside it (no machine paths in docs)."""
    from pathlib import Path

    path = Path(path).resolve()
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def summarise(cfg, identity: dict, records: list) -> dict:
    """The summary (module docstring) of a run's ``records`` (scene order) for settings ``cfg``."""
    values = cfg.node_values(cfg.tasks[0], "")
    node_parameters = {k: v for k, v in values.items() if k not in ("task", "weights")}
    methods = {name: {"weights": {t: _shown(cfg.weights_path(t, name)) for t in cfg.tasks},
                      "sha256": {t: identity["weights"][t][name] for t in cfg.tasks}} for name in cfg.methods}
    results: dict = {}
    for task in cfg.tasks:
        for split in cfg.splits:
            rows = [r for r in records if r["task"] == task and r["split"] == split]
            results.setdefault(task, {})[split] = split_summary(rows, list(cfg.methods), int(cfg.top_k),
                                                                int(cfg.oracle_draws))
    config = {"tasks": list(cfg.tasks), "splits": list(cfg.splits), "scenes": int(cfg.scenes), "seed": int(cfg.seed),
              "top_k": int(cfg.top_k), "oracle_draws": int(cfg.oracle_draws), "scan_normals": bool(cfg.scan_normals),
              "n_points": int(cfg.n_points), "object_points": int(cfg.object_points), "camera": dict(cfg.camera),
              "env_config": dict(cfg.env_config), "node_parameters": node_parameters, "methods": methods,
              "seed_rule": SEED_RULE}
    from o2o_afford_ros.tools.suggestion_eval import SCHEMA

    return {"schema": SCHEMA, "config": config, "results": results}
