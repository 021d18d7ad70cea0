"""Paired comparison of two ``o2o eval-suggestions`` runs on the same scenes (pure; no simulator).

Each run's ``RECORDS`` folder (``records.jsonl`` and ``plan.json``,
:mod:`o2o_afford_ros.tools.suggestion_eval`) holds one record per scene.  Scene j of (seed,
task, split) is a pure function of those four, so two runs with the same seed have the same
scenes whatever their node parameters: a variant is judged against a baseline **per
scene**.  For each (task, split) present in both, over the scenes both ran (matched by
(task, split, index), and refused when their ``scene_seed`` or held object differ):

- success@1 and success@k of one model method (default ``ours``) in each run;
- the paired difference (variant - baseline, per-scene 0/1 outcomes), its mean and 95 %
  percentile bootstrap over scenes (:func:`~o2o_afford_ros.tools.suggestion_summary.paired_difference`:
  2000 draws, seed 0);
- the exact McNemar test: of the scenes where the two disagree, how many the variant wins;
  the two-sided binomial p-value of that split under "either is as likely".

    python -m o2o_afford_ros.tools.suggestion_compare BASE_RECORDS VARIANT_RECORDS... [--json OUT]

prints one markdown row per variant, task and split.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from o2o_afford_ros.tools.suggestion_eval import PLAN_NAME, read_records
from o2o_afford_ros.tools.suggestion_summary import paired_difference, rate


def scene_outcomes(records: dict, method: str, k: int) -> dict:
    """``{(task, split, index): (at1, atk)}`` (0/1) of ``method`` in ``records``
    (:func:`~o2o_afford_ros.tools.suggestion_eval.read_records`'s dict)."""
    out = {}
    for key, rec in records.items():
        if method not in rec["methods"]:
            raise ValueError(f"scene {key} has no method {method!r} (it has {', '.join(rec['methods'])})")
        sugg = rec["methods"][method]["suggestions"]
        out[key] = (int(bool(sugg) and sugg[0].get("label") is True),
                    int(any(t.get("label") is True for t in sugg[:k])))
    return out


def mcnemar_exact(wins: int, losses: int) -> float:
    """Two-sided exact McNemar p-value: ``wins`` scenes only the variant succeeds in,
    ``losses`` only the baseline; binomial(wins + losses, 1/2), doubled smaller tail, at most 1."""
    n = int(wins) + int(losses)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(wins, losses) + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def _same_scene(a: dict, b: dict) -> bool:
    return a.get("scene_seed") == b.get("scene_seed") and a.get("held") == b.get("held")


def compare(base: dict, variant: dict, method: str = "ours", k: int = 5) -> dict:
    """``{task: {split: block}}`` for the scenes in both record dicts (module docstring).

    block = ``{"scenes", "base": {"success_at_1": R, "success_at_k": R}, "variant": {...},
    "success_at_1": {"diff", "ci95", "wins", "losses", "mcnemar_p"}, "success_at_k": {...}}``
    with R as in the summary (:func:`~o2o_afford_ros.tools.suggestion_summary.rate`).
    ValueError when a shared scene differs between the runs (other seeds or scene rules).
    """
    shared = sorted(set(base) & set(variant))
    for key in shared:
        if not _same_scene(base[key], variant[key]):
            raise ValueError(f"scene {key} differs between the runs (scene seed or held object): "
                             f"not the same scenes, so not a paired comparison")
    ob, ov = scene_outcomes({q: base[q] for q in shared}, method, k), \
        scene_outcomes({q: variant[q] for q in shared}, method, k)
    out: dict = {}
    for task, split in sorted({(t, s) for t, s, _ in shared}):
        keys = [q for q in shared if q[:2] == (task, split)]
        block: dict = {"scenes": len(keys), "base": {}, "variant": {}}
        for col, name in ((0, "success_at_1"), (1, "success_at_k")):
            a = [ov[q][col] for q in keys]
            b = [ob[q][col] for q in keys]
            wins = sum(x > y for x, y in zip(a, b))
            losses = sum(x < y for x, y in zip(a, b))
            block["base"][name] = rate(sum(b), len(b))
            block["variant"][name] = rate(sum(a), len(a))
            block[name] = {**paired_difference(a, b), "wins": wins, "losses": losses,
                           "mcnemar_p": float(mcnemar_exact(wins, losses))}
        out.setdefault(task, {})[split] = block
    return out


def load_run(directory) -> tuple[dict, dict]:
    """(records dict, plan dict) of a ``--records`` folder."""
    directory = Path(directory).expanduser()
    plan_path = directory / PLAN_NAME
    if not plan_path.exists():
        raise ValueError(f"{directory} is not an eval-suggestions records folder (no {PLAN_NAME})")
    return read_records(directory), json.loads(plan_path.read_text())


def _pts(d: dict) -> str:
    lo, hi = d["ci95"]
    return f"{100 * d['diff']:+.0f} [{100 * lo:+.0f}, {100 * hi:+.0f}]"


def _pct(r: dict) -> str:
    return f"{100 * r['rate']:.0f} % ({r['successes']}/{r['scenes']})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m o2o_afford_ros.tools.suggestion_compare",
                                 description="paired per-scene comparison of eval-suggestions runs")
    ap.add_argument("base", help="the baseline's --records folder")
    ap.add_argument("variants", nargs="+", help="the variants' --records folders")
    ap.add_argument("--method", default="ours", help="model method to compare (default ours)")
    ap.add_argument("--json", default=None, help="write the comparisons here")
    args = ap.parse_args(argv)
    base, base_plan = load_run(args.base)
    results = {}
    print("| variant | task, split | scenes | success@1 base / variant | diff @1 [95 %] | McNemar p @1 "
          "| success@k base / variant | diff @k [95 %] |")
    print("|---|---|---|---|---|---|---|---|")
    for path in args.variants:
        records, plan = load_run(path)
        if plan.get("seed") != base_plan.get("seed") or plan.get("top_k") != base_plan.get("top_k"):
            raise ValueError(f"{path}: seed or top_k differ from {args.base}")
        res = compare(base, records, args.method, int(plan["top_k"]))
        name = Path(path).expanduser().name
        results[name] = {"node_params": plan.get("node_params", {}), "results": res}
        for task, splits in res.items():
            for split, b in splits.items():
                one, kk = b["success_at_1"], b["success_at_k"]
                print(f"| {name} | {task}, {split} | {b['scenes']} | {_pct(b['base']['success_at_1'])} / "
                      f"{_pct(b['variant']['success_at_1'])} | {_pts(one)} | {one['mcnemar_p']:.2g} | "
                      f"{_pct(b['base']['success_at_k'])} / {_pct(b['variant']['success_at_k'])} | {_pts(kk)} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"base": Path(args.base).expanduser().name, "method": args.method,
                                               "variants": results}, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
