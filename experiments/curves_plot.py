"""Learning-curve figures of the results run: ``docs/results/<task>-learning-curves.png``.

    python -m experiments.curves_plot --records experiments/records --out docs/results [TASK...]

One PNG per task with two panels, one line per method: validation AP (%) against the
training step, and against training CPU-hours (log.csv ``wall_s`` x the run's torch
threads from its checkpoint.json, / 3600; a run without a thread record is left out of
that panel).  Each point whose log row has its bootstrap AP error (``val_ap_se``, logged
at every validation since it existed) carries an error bar of +-1 standard error; logs
written before have none and are drawn as lines alone.  Where a log has its validation
ROC-AUC (``val_auc``, logged since it existed; independent of the split's positive rate), a
third panel shows it against the step; a task whose logs have none keeps the two panels.
A dashed line marks the task's
table step (ours' last validated step).  Read from the records alone
(``experiments.records_io``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from experiments.records_io import Records
from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES


def validation_curve(records: Records, task: str, method: str) -> dict[str, np.ndarray] | None:
    """``{"step" [k], "cpu_hours" [k] (nan where unknown), "ap" [k] (fraction), "ap_se" [k]
    (fraction, nan where the log has no val_ap_se), "auc" [k] (fraction, nan where it has no
    val_auc)}`` of the log rows of one run that hold
    a validation AP, None without any."""
    rows = [r for r in records.log(task, method) if not math.isnan(r["val_ap"])]
    if not rows:
        return None
    threads = records.threads(task, method)
    hours = [r["wall_s"] * threads / 3600.0 if threads else math.nan for r in rows]
    return {"step": np.array([int(r["step"]) for r in rows]), "cpu_hours": np.array(hours, dtype=np.float64),
            "ap": np.array([r["val_ap"] for r in rows], dtype=np.float64),
            "ap_se": np.array([_number(r.get("val_ap_se")) for r in rows], dtype=np.float64),
            "auc": np.array([_number(r.get("val_auc")) for r in rows], dtype=np.float64)}


def _number(value) -> float:
    """A log cell as a float, nan where the log has none."""
    return math.nan if value is None else float(value)


def _validation_note(records: Records, task: str) -> str:
    """`` (N validation trials of SPLIT)`` from ours' train config (``val_size`` None: the
    whole split) and the validation manifest."""
    config = ((records.checkpoint(task, "ours") or {}).get("extra") or {}).get("train_config") or {}
    splits = [(split, m.get("trials")) for use, split, m in records.splits(task) if use == "validation"]
    size = config.get("val_size", 0)
    if size == 0 or len(splits) != 1 or not splits[0][1]:
        return ""
    return f" ({splits[0][1] if size is None else min(size, splits[0][1])} validation trials of {splits[0][0]})"


def _error_bars(ax, x: np.ndarray, curve: dict, color) -> bool:
    """+-1 standard error bars at the points of ``curve`` with a finite ``ap_se`` (points);
    False where it has none."""
    known = np.isfinite(curve["ap_se"]) & np.isfinite(x)
    if known.any():
        ax.errorbar(x[known], 100 * curve["ap"][known], yerr=100 * curve["ap_se"][known], fmt="none",
                    ecolor=color, elinewidth=0.8, alpha=0.6)
    return bool(known.any())


def plot_task(records: Records, task: str, out: str | Path) -> Path | None:
    """Write the figure of ``task`` to ``out``; None (nothing written) without a logged run."""
    curves = {m: c for m in METHODS if (c := validation_curve(records, task, m)) is not None}
    if not curves:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    step = records.table_step(task)
    with_auc = any(np.isfinite(c["auc"]).any() for c in curves.values())
    if with_auc:
        fig, (by_step, by_hours, auc_by_step) = plt.subplots(1, 3, figsize=(16, 4))
        by_hours.sharey(by_step)
    else:
        fig, (by_step, by_hours) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    bars = False
    for method, curve in curves.items():
        line, = by_step.plot(curve["step"], 100 * curve["ap"], label=method, linewidth=1.4)
        known_auc = np.isfinite(curve["auc"])
        if with_auc and known_auc.any():
            auc_by_step.plot(curve["step"][known_auc], 100 * curve["auc"][known_auc], color=line.get_color(),
                             label=method, linewidth=1.4)
        bars |= _error_bars(by_step, curve["step"].astype(np.float64), curve, line.get_color())
        known = np.isfinite(curve["cpu_hours"])
        if known.any():
            by_hours.plot(curve["cpu_hours"][known], 100 * curve["ap"][known], color=line.get_color(),
                          label=method, linewidth=1.4)
            _error_bars(by_hours, curve["cpu_hours"], curve, line.get_color())
    if step is not None:
        by_step.axvline(step, color="0.4", linestyle="--", linewidth=1, label=f"table step {step}")
    by_step.set_xlabel("training step")
    by_hours.set_xlabel("training CPU-hours (wall time x threads)")
    by_step.set_ylabel("validation AP (%)")
    axes = (by_step, by_hours)
    if with_auc:
        auc_by_step.set_xlabel("training step")
        auc_by_step.set_ylabel("validation ROC-AUC (%)")
        axes += (auc_by_step,)
    for ax in axes:
        ax.grid(alpha=0.3)
    by_step.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{task}: validation AP{' and ROC-AUC' if with_auc else ''} during training"
                 f"{_validation_note(records, task)}"
                 + ("; bars: +-1 bootstrap standard error" if bars else ""))
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.curves_plot", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("tasks", nargs="*", metavar="TASK", help="default: every task with a logged run")
    parser.add_argument("--records", type=Path, default=Path("experiments/records"))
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
