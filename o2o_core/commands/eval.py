"""``o2o eval``: F-score and AP (threshold 0.5), ROC-AUC and rate-matched AP of trained runs
on the held-out splits.

    o2o eval --task placement --data data --runs runs/placement-ours runs/placement-b-bbox
             [--out report.json] [--markdown table.md] [--figures DIR] [--by-category]
             [--reuse earlier.json ... [--carry-over STEP]] [--train-data DIR | --reference-rate R]
    o2o eval --from-reports r1.json r2.json ... --markdown table.md [--ablation] [--by-category]

Evaluates every trial of DIR/<task>/train_cat_test_shape and DIR/<task>/test_cat as it
was simulated (no augmentation, no rebalancing).  A RUN is a training run directory
(its checkpoint.safetensors) or a .safetensors file (e.g. o2o_core/weights/<task>.safetensors).
Prints the paper-style table (cells "train-category test shapes / test categories"), the
same table of the rate-independent metrics (ROC-AUC, and the AP at a reference positive
rate pi_ref: the training split's, from its manifest under ``--train-data`` or ``--data``,
else from the training data the checkpoints record; o2o_core/evaluation/rate_metrics.py),
the reference rate and where it comes from, and every run's AP, rate-matched AP and AUC
with 95 % bootstrap intervals; ``--by-category`` adds each run's AP, rate-matched AP and
AUC per scene and acting-object category of every split.
The report records each evaluated trial's categories and every run's per-trial scores.
``--reuse`` takes a run's scores from an earlier report instead of scoring it again when
they are the same weights (sha256) on the same trials (o2o_core/evaluation/reuse.py);
``--carry-over STEP`` also keeps the reused reports' entries of the other methods at training
step STEP, scored on the same trials, whose checkpoints may be gone (a report completed after
its run directories were lost).  The work is o2o_core/evaluation/runs.py (``evaluate_runs``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from o2o_core.tasks import TASK_NAMES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="evaluate trained runs: F-score / AP per split, tables, figures",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=TASK_NAMES)
    p.add_argument("--data", help="dataset directory (DIR/<task>/<split>/shard-*.h5)")
    p.add_argument("--runs", nargs="+", help="run directories or .safetensors checkpoints")
    p.add_argument("--out", help="write the JSON report here")
    p.add_argument("--markdown", help="write the Markdown table here")
    p.add_argument("--from-reports", nargs="+", metavar="REPORT",
                   help="no evaluation: build the table from earlier --out reports")
    p.add_argument("--ablation", action="store_true", help="the ablation table (Ablated vs Ours)")
    p.add_argument("--max-trials", type=int, default=None, help="evaluate a seeded subset per split")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--device", default="auto", help="auto | cpu | cuda[:N]")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--seed", type=int, default=0, help="decides subsets and point subsampling")
    p.add_argument("--by-category", action="store_true",
                   help="also print each run's AP per scene and acting-object category of every split")
    p.add_argument("--figures", help="write Fig.5/Fig.6-style PNGs of each run here")
    p.add_argument("--figure-count", type=int, default=3, help="scenes per heatmap figure")
    p.add_argument("--reuse", nargs="+", metavar="REPORT", default=(),
                   help="earlier --out reports: a run whose weights (sha256) these already scored on the "
                        "same trials is copied from them, not scored again (--out may name one of them)")
    p.add_argument("--carry-over", type=int, metavar="STEP", default=None,
                   help="with --reuse: also keep their entries of methods not among --runs that were "
                        "trained STEP steps and scored the same trials (their checkpoints need not exist; "
                        "marked carried_over)")
    p.add_argument("--train-data", metavar="DIR",
                   help="where the training split is (DIR/<task>/train_cat_train_shape/manifest.json): its "
                        "positive rate is the rate-matched AP's reference (default: --data, then the training "
                        "data the checkpoints record)")
    p.add_argument("--reference-rate", type=float, default=None, metavar="R",
                   help="the rate-matched AP's reference positive rate in (0, 1), instead of the training split's")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from o2o_core.evaluation.rate_metrics import add_rate_metrics, resolve_reference_rate
    from o2o_core.evaluation.report import load_reports, write_report
    from o2o_core.evaluation.reuse import load_reusable
    from o2o_core.evaluation.runs import category_text, evaluate_runs, markdown_summary

    if args.from_reports:
        reports = load_reports(args.from_reports)
        for report in reports:              # reports of any age: the metrics from their per-trial scores
            recorded = None if args.reference_rate is not None or args.train_data else report.get("reference_rate")
            add_rate_metrics(report, recorded or resolve_reference_rate(
                report["task"], report, args.reference_rate, (args.train_data,)))
    else:
        missing = [flag for flag, value in (("--task", args.task), ("--data", args.data), ("--runs", args.runs))
                   if not value]
        if missing:
            raise ValueError(f"needs {', '.join(missing)} (or --from-reports)")
        if args.max_trials is not None and args.max_trials < 1:
            raise ValueError("--max-trials must be >= 1")
        if args.carry_over is not None and not args.reuse:
            raise ValueError("--carry-over needs --reuse REPORT (the report whose entries it keeps)")
        if args.threads:
            import torch
            torch.set_num_threads(args.threads)
        report = evaluate_runs(args.task, args.data, args.runs, args.max_trials, args.batch_size,
                               args.device, args.seed, not args.no_progress, args.figures, args.figure_count,
                               load_reusable(args.reuse), args.carry_over, args.train_data,
                               args.reference_rate)
        if args.out:
            write_report(report, args.out)
        reports = [report]
    table = markdown_summary(reports, args.ablation)
    if args.by_category:
        for report in reports:
            text = category_text(report)
            if not text:
                print(f"note: the {report['task']} report records no trial categories (written by an older "
                      "o2o eval, or without per-trial scores); evaluate again for --by-category", file=sys.stderr)
            table += "\n" + text if text else ""
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(table)
    print(table, end="")
    return 0
