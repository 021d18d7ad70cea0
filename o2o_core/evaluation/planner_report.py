"""'What a planner gets': the Markdown section and the figure of an ``o2o eval-suggestions`` JSON.

    from o2o_core.evaluation.planner_report import planner_section, success_figure
    text = planner_section(json.load(open("docs/results/suggestions.json")), "docs/results/suggestions.json")
    success_figure(summary, "docs/results/suggestions.png")

The JSON's schema is in o2o_afford_ros/suggestion_summary.py (``o2o-eval-suggestions/1``).
Both functions read only that dict, so the results page can call them on a stored file.
"""

from __future__ import annotations

SCHEMA = "o2o-eval-suggestions/1"


def _check(summary: dict) -> None:
    if summary.get("schema") != SCHEMA:
        raise ValueError(f"not an o2o eval-suggestions summary (schema {summary.get('schema')!r}, "
                         f"expected {SCHEMA!r})")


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


def _ordered(summary: dict):
    """(task, split, block, method names) in the run's task and split order, models first,
    then random, then the heuristic (a JSON file written with sorted keys loses that order)."""
    cfg = summary["config"]
    rank = {"model": 0, "random": 1, "heuristic": 2}
    results = summary["results"]
    tasks = [t for t in cfg.get("tasks", []) if t in results] + sorted(set(results) - set(cfg.get("tasks", [])))
    for task in tasks:
        splits = results[task]
        order = [s for s in cfg.get("splits", []) if s in splits] + sorted(set(splits) - set(cfg.get("splits", [])))
        for split in order:
            block = splits[split]
            models = list(cfg.get("methods", {}))
            names = sorted(block["methods"], key=lambda n: (rank.get(block["methods"][n]["kind"], 3),
                                                            models.index(n) if n in models else 0, n))
            yield task, split, block, names


def planner_section(summary: dict, source: str | None = None, heading: str = "## What a planner gets") -> str:
    """Markdown: per task and split, success@1 / success@k by method with 95 % intervals and
    counts, the oracle rate, the paired differences, and the command's settings.
    ``source``: the JSON's path, named in the text.  ValueError on another schema."""
    _check(summary)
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
    for task, split, block, names in _ordered(summary):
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


def success_figure(summary: dict, path) -> None:
    """PNG at ``path``: success@1 by method, one panel per task, a bar per split with its
    95 % interval, the oracle rate as a dashed line per split."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    _check(summary)
    rows: dict = {}
    for task, split, block, names in _ordered(summary):
        rows.setdefault(task, []).append((split, block, names))
    fig, axes = plt.subplots(1, len(rows), figsize=(5.2 * len(rows), 3.8), squeeze=False)
    for ax, (task, splits) in zip(axes[0], rows.items()):
        names = splits[0][2]
        width = 0.8 / max(1, len(splits))
        x = np.arange(len(names))
        for s, (split, block, _) in enumerate(splits):
            rates, err = [], [[], []]
            for name in names:
                r = block["methods"][name]["success_at_1"]
                v = r["rate"] or 0.0
                lo, hi = r["ci95"] or (v, v)
                rates.append(v)
                err[0].append(v - lo)
                err[1].append(hi - v)
            pos = x - 0.4 + width * (s + 0.5)
            bars = ax.bar(pos, rates, width, yerr=err, capsize=3, label=f"{split} (n={block['scenes']})")
            oracle = block["oracle"]["rate"]
            if oracle is not None:
                ax.hlines(oracle, x[0] - 0.45, x[-1] + 0.45, colors=bars[0].get_facecolor(), linestyles="--",
                          linewidth=1)
        ax.set_xticks(x, names)
        ax.set_ylim(0, 1)
        ax.set_ylabel("success@1")
        ax.set_title(f"{task} (dashed: oracle, any of {summary['config']['oracle_draws']} random)")
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
