"""Learning-curve figures of the results run: ``docs/results/<task>-learning-curves.png``.

    python -m o2o_core.evaluation.curves_plot --records docs/results/records --out docs/results [TASK...]

One PNG per task with two panels, one line per method: validation AP (%) against the
training step, and against training CPU-hours (log.csv ``wall_s`` x the run's torch
threads from its checkpoint.json, / 3600; a run without a thread record is left out of
that panel).  A dashed line marks the task's table step (ours' last validated step).
Read from the records alone (``o2o_core.evaluation.records``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from o2o_core.evaluation.records import Records
from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES


def validation_curve(records: Records, task: str, method: str) -> dict[str, np.ndarray] | None:
    """``{"step" [k], "cpu_hours" [k] (nan where unknown), "ap" [k] (fraction)}`` of the log
    rows of one run that hold a validation AP, None without any."""
    rows = [r for r in records.log(task, method) if not math.isnan(r["val_ap"])]
    if not rows:
        return None
    threads = records.threads(task, method)
    hours = [r["wall_s"] * threads / 3600.0 if threads else math.nan for r in rows]
    return {"step": np.array([int(r["step"]) for r in rows]), "cpu_hours": np.array(hours, dtype=np.float64),
            "ap": np.array([r["val_ap"] for r in rows], dtype=np.float64)}


def _validation_note(records: Records, task: str) -> str:
    """`` (N validation trials of SPLIT)`` from ours' train config and the validation manifest."""
    config = ((records.checkpoint(task, "ours") or {}).get("extra") or {}).get("train_config") or {}
    splits = [(split, m.get("trials")) for use, split, m in records.splits(task) if use == "validation"]
    if not config.get("val_size") or len(splits) != 1 or not splits[0][1]:
        return ""
    return f" ({min(config['val_size'], splits[0][1])} validation trials of {splits[0][0]})"


def plot_task(records: Records, task: str, out: str | Path) -> Path | None:
    """Write the figure of ``task`` to ``out``; None (nothing written) without a logged run."""
    curves = {m: c for m in METHODS if (c := validation_curve(records, task, m)) is not None}
    if not curves:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    step = records.table_step(task)
    fig, (by_step, by_hours) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for method, curve in curves.items():
        line, = by_step.plot(curve["step"], 100 * curve["ap"], label=method, linewidth=1.4)
        known = np.isfinite(curve["cpu_hours"])
        if known.any():
            by_hours.plot(curve["cpu_hours"][known], 100 * curve["ap"][known], color=line.get_color(),
                          label=method, linewidth=1.4)
    if step is not None:
        by_step.axvline(step, color="0.4", linestyle="--", linewidth=1, label=f"table step {step}")
    by_step.set_xlabel("training step")
    by_hours.set_xlabel("training CPU-hours (wall time x threads)")
    by_step.set_ylabel("validation AP (%)")
    for ax in (by_step, by_hours):
        ax.grid(alpha=0.3)
    by_step.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{task}: validation AP during training{_validation_note(records, task)}")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m o2o_core.evaluation.curves_plot", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("tasks", nargs="*", metavar="TASK", help="default: every task with a logged run")
    parser.add_argument("--records", type=Path, default=Path("docs/results/records"))
    parser.add_argument("--out", type=Path, default=Path("docs/results"), help="directory of the PNGs")
    args = parser.parse_args(argv)
    unknown = [t for t in args.tasks if t not in TASK_NAMES]
    if unknown:
        parser.error(f"unknown task(s) {', '.join(unknown)}; expected {', '.join(TASK_NAMES)}")
    records = Records.at(args.records)
    for task in args.tasks or TASK_NAMES:
        path = plot_task(records, task, args.out / f"{task}-learning-curves.png")
        print(f"wrote {path}" if path else f"{task}: no logged run in {args.records}; no figure")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
