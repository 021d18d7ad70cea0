"""The figure of an ``o2o eval-suggestions`` JSON: success@1 by method, and how to read its blocks.

    from o2o_core.evaluation.suggestion_figure import success_figure
    success_figure(summary, "suggestions.png")

The JSON's schema (``o2o-eval-suggestions/1``) is in o2o_afford_ros/suggestion_summary.py;
``o2o eval-suggestions`` draws this figure beside its ``--out`` JSON, and the results page's Markdown section
of the same JSON (experiments/planner_report.py) walks the blocks in :func:`ordered_blocks`' order.
"""

from __future__ import annotations

SCHEMA = "o2o-eval-suggestions/1"


def check_summary(summary: dict) -> None:
    """ValueError unless ``summary`` is an ``o2o eval-suggestions`` summary of this schema."""
    if summary.get("schema") != SCHEMA:
        raise ValueError(f"not an o2o eval-suggestions summary (schema {summary.get('schema')!r}, "
                         f"expected {SCHEMA!r})")


def ordered_blocks(summary: dict):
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


def success_figure(summary: dict, path) -> None:
    """PNG at ``path``: success@1 by method, one panel per task, a bar per split with its
    95 % interval, the oracle rate as a dashed line per split."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    check_summary(summary)
    rows: dict = {}
    for task, split, block, names in ordered_blocks(summary):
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
