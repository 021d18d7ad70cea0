"""Validation AP against training seconds for several runs (does a change learn as well per CPU-second?).

    python -m experiments.studies.curve_compare RUN_A RUN_B [--labels A B] [--out curves.png] [--json out.json]

Reads each run's ``log.csv`` (:func:`o2o_core.training.logger.read_log`): ``wall_s`` is the
run's training time (validation and checkpoints excluded), ``val_ap`` its validation AP.
Prints, for each run, the AP reached within budgets of 25/50/75/100 % of the shortest run's
training time (the last validation at or before the budget), and optionally plots the curves.
With one intra-op thread per run, training seconds are CPU-seconds of one core.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from o2o_core.training.logger import read_log


def ap_by_training_seconds(run_dir: str | Path) -> list[tuple[float, int, float]]:
    """[(wall_s, step, val_ap)] of a run, in step order; ValueError when it logged no validation."""
    path = Path(run_dir) / "log.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist (not a training run directory?)")
    points = [(float(r["wall_s"]), int(r["step"]), float(r["val_ap"])) for r in read_log(path)
              if r.get("val_ap") not in (None, "") and r.get("wall_s") not in (None, "")]
    if not points:
        raise ValueError(f"{path} holds no row with both wall_s and val_ap (was --val-every a multiple of "
                         "--log-every?)")
    return points


def ap_within(curve: list[tuple[float, int, float]], budget_s: float) -> float | None:
    """val_ap of the last validation at or before ``budget_s`` training seconds (None: none yet)."""
    within = [ap for wall, _, ap in curve if wall <= budget_s + 1e-9]
    return within[-1] if within else None


def compare(runs: list[Path], labels: list[str]) -> dict:
    """Curves and AP-at-budget table of ``runs`` (JSON-able)."""
    curves = {label: ap_by_training_seconds(run) for run, label in zip(runs, labels)}
    shortest = min(curve[-1][0] for curve in curves.values())
    budgets = [round(shortest * f, 1) for f in (0.25, 0.5, 0.75, 1.0)]
    return {"budgets_s": budgets,
            "ap_within_budget": {label: [ap_within(c, b) for b in budgets] for label, c in curves.items()},
            "curves": {label: [{"wall_s": w, "step": s, "val_ap": ap} for w, s, ap in c]
                       for label, c in curves.items()}}


def plot(result: dict, out: Path, title: str) -> Path:
    """Validation AP (%) against training seconds, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    for label, points in result["curves"].items():
        ax.plot([p["wall_s"] for p in points], [100 * p["val_ap"] for p in points], marker="o", ms=3, label=label)
    ax.set_xlabel("training seconds (validation excluded)")
    ax.set_ylabel("validation AP (%)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (each with log.csv)")
    parser.add_argument("--labels", nargs="+", help="one label per run (default: directory names)")
    parser.add_argument("--out", type=Path, help="write the plot here (PNG)")
    parser.add_argument("--title", default="validation AP vs training seconds")
    parser.add_argument("--json", type=Path, help="also write the curves and table as JSON here")
    args = parser.parse_args(argv)
    labels = args.labels or [run.name for run in args.runs]
    if len(labels) != len(args.runs):
        parser.error(f"{len(args.runs)} runs but {len(labels)} labels")
    try:
        result = compare(args.runs, labels)
    except (ValueError, FileNotFoundError) as exc:
        parser.exit(2, f"curve_compare: error: {exc}\n")
    print("| run | " + " | ".join(f"AP within {b:g} s" for b in result["budgets_s"]) + " |")
    print("|---|" + "---|" * len(result["budgets_s"]))
    for label, aps in result["ap_within_budget"].items():
        print(f"| {label} | " + " | ".join("-" if ap is None else f"{100 * ap:.1f}" for ap in aps) + " |")
    if args.out:
        print(f"plot: {plot(result, args.out, args.title)}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
