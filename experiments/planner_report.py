"""'What a planner gets': docs/RESULTS.md's Markdown section of an ``o2o eval-suggestions`` JSON.

    from experiments.planner_report import planner_section
    text = planner_section(json.load(open("docs/results/eval_suggestions.json")), "docs/results/eval_suggestions.json")

The JSON's schema is in o2o_afford_ros/suggestion_summary.py (``o2o-eval-suggestions/1``).
It reads only that dict, so the results page can call it on a stored file; the figure of the
same JSON is the library's (o2o_core/evaluation/suggestion_figure.py, ``o2o eval-suggestions``).
"""

from __future__ import annotations

from o2o_core.evaluation.suggestion_figure import check_summary, ordered_blocks


def _cell(r: dict | None) -> str:
    """``41 % [29-54] (17/41)`` from a rate block, ``-`` when empty."""
    if not r or r.get("rate") is None:
        return "-"
    lo, hi = r["ci95"]
    return f"{100 * r['rate']:.0f} % [{100 * lo:.0f}-{100 * hi:.0f}] ({r['successes']}/{r['scenes']})"


def _diff(d: dict | None) -> str:
    if not d or d.get("diff") is None:
        return "-"
    lo, hi = d["ci95"]
    return f"{100 * d['diff']:+.0f} pts [{100 * lo:+.0f}, {100 * hi:+.0f}]"


def planner_section(summary: dict, source: str | None = None, heading: str = "## What a planner gets") -> str:
    """Markdown: per task and split, success@1 / success@k by method with 95 % intervals and
    counts, the oracle rate, the paired differences, and the command's settings.
    ``source``: the JSON's path, named in the text.  ValueError on another schema."""
    check_summary(summary)
    cfg = summary["config"]
    k = cfg["top_k"]
    params = cfg.get("node_parameters", {})
    lines = [heading, "",
             f"The node's top-{k} start poses simulated in fresh scenes (their own seeds, never in a "
             f"generated split) with the labels' success criteria, next to a random applicable point, "
             f"a geometric heuristic (flat support, free swept volume, from the scan) and an oracle "
             f"estimate (any of {cfg['oracle_draws']} random applicable points succeeds). "
             f"Node parameters: top_k {k}, yaw_samples {params.get('yaw_samples')}, "
             f"suggestion_min_distance {params.get('suggestion_min_distance')}, "
             f"min_score {params.get('min_score')}, num_seeds {params.get('num_seeds')}. "
             f"Rates over scenes with 95 % Wilson intervals and counts"
             + (f"; data: `{source}`." if source else "."), ""]
    for task, split, block, names in ordered_blocks(summary):
        lines += [f"**{task}, {split}** ({block['scenes']} scenes; oracle {_cell(block['oracle'])})", "",
                  f"| method | success@1 | success@{k} | success by rank 1..{k} | top-1 failure reasons |",
                  "|---|---|---|---|---|"]
        for name in names:
            m = block["methods"][name]
            ranks = ", ".join("-" if r["rate"] is None else f"{100 * r['rate']:.0f}" for r in m["ranks"])
            reasons = ", ".join(f"{why} {n}" for why, n in m["top1_failures"].items())
            label = {"random": "random point", "heuristic": "geometric heuristic"}.get(name, f"`{name}`")
            lines.append(f"| {label} | {_cell(m['success_at_1'])} | {_cell(m['success_at_k'])} | {ranks} | "
                         f"{reasons or '-'} |")
        pairs = [f"{a} {_diff(d['success_at_1'])}" for a, d in block.get("paired", {}).items()]
        if pairs:
            lines += ["", "Paired success@1 differences (bootstrap over scenes): " + "; ".join(pairs) + "."]
        lines.append("")
    run = summary.get("run") or {}
    if run:
        lines.append(f"Run: {run.get('date')}, {run.get('workers')} worker(s) on {run.get('cpu')}.")
        lines.append("")
    return "\n".join(lines)
