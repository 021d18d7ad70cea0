"""Picking a results run up again from its committed records after ``data/`` and ``runs/`` are lost.

    python -m experiments.restore [--records experiments/records] [--runs runs]
        [--data data] [--eval-data data-eval] [--check-data] [--check-runs]
        [--to-train "b-posnor b-bbox ..."] TASK...

The records (experiments/records_io.py) hold no shards and no weights.  Generation and
training are deterministic, so the same commands make the same splits and runs again
(docs/RESULTS.md, "Commands"); two things need not be made again, and this puts them back:

- the task's evaluation report, as ``RUNS/eval/<task>.json``: ``o2o eval --reuse`` it with
  ``--carry-over STEP`` and the methods whose checkpoints are gone keep their scores, once the
  regenerated evaluation splits are found to hold the same trials with the same labels;
- ours' ``log.csv``, as ``RUNS/<task>-ours/log.csv``: it fixes the step budget of the other
  methods (ours' last validated step) without training ours again.

Nothing that exists is overwritten.  ``--check-data`` compares every split of the task that
exists under DATA / EVAL_DATA with its record (``o2o_core.data.manifest.data_differences``:
the trials, labels' counts, categories, shards and seeds; not the timings) and exits 1 when
one differs: a split that does not match its record cannot stand in for it.
``--check-runs`` does the same for the runs trained again: every logged row of a run's
``log.csv`` (loss, accuracy, learning rate, validation metrics; not ``wall_s`` or
``samples_per_s``) must equal its record's row of the same step, which holds when training
is bit-reproducible (same data, seed, threads, torch and CPU kind).  ``--to-train METHODS``
prints which of METHODS the task's report (under RUNS) does not hold at the table step:
the ones to train again (``experiments/pipeline.sh rebuild``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from experiments.recipe import Recipe
from experiments.records_io import Records, report_path
from o2o_core.data.manifest import data_differences, part_of, read_manifest
from o2o_core.data.schema import split_dir
from o2o_core.evaluation.report import read_report, write_report
from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES
from o2o_core.training.logger import read_log

#: log.csv columns that time a run rather than describe what it learned.
TIMING_COLUMNS = ("wall_s", "samples_per_s")


def restore_run_files(records: Path, runs: Path, task: str) -> list[Path]:
    """Copy ``task``'s evaluation report and ours' log.csv from ``records`` into ``runs``
    where they are missing there; returns the paths written."""
    records, runs = Path(records), Path(runs)
    written = []
    report = report_path(records / "eval", task)
    dest = runs / "eval" / f"{task}.json"
    if report is not None and report_path(runs / "eval", task) is None:
        dest.parent.mkdir(parents=True, exist_ok=True)
        write_report(read_report(report), dest)
        written.append(dest)
    log = records / "runs" / f"{task}-ours" / "log.csv"
    dest = runs / f"{task}-ours" / "log.csv"
    if log.is_file() and not dest.exists():
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(log.read_bytes())
        written.append(dest)
    return written


def check_splits(records: Path, data: Path, eval_data: Path, task: str) -> list[tuple[str, str, str, bool]]:
    """``(use, split, verdict, ok)`` of every recorded split of ``task``.

    ``use``: training / validation / evaluation.  Verdicts: ``same trials as the record``;
    ``not generated``; ``unfinished: N of M trials`` (a part of the record made again:
    ``o2o_core.data.manifest.part_of``; ok); ``differs from the record in KEYS`` (not ok).
    """
    roots = {"training": Path(data), "validation": Path(data), "evaluation": Path(eval_data)}
    out = []
    for use, split, recorded in Records.at(records).splits(task):
        now = read_manifest(split_dir(roots[use], task, split), missing_ok=True)
        if now is None:
            out.append((use, split, "not generated", True))
            continue
        differences = data_differences(recorded, now)
        if not differences:
            out.append((use, split, "same trials as the record", True))
        elif part_of(recorded, now):
            out.append((use, split, f"unfinished: {now.get('trials', 0)} of {recorded.get('trials')} trials", True))
        else:
            out.append((use, split, f"differs from the record in {', '.join(differences)}", False))
    return out


def check_runs(records: Path, runs: Path, task: str) -> list[tuple[str, str, bool]]:
    """``(method, verdict, ok)`` of every method of ``task`` with a log.csv both on record and
    under ``runs``.  Verdicts: ``same as the record to step N``; ``unfinished: same as the
    record to step N of M`` (ok); ``differs from the record at step S in COLUMNS`` (not ok);
    a run logged past its record is compared on the steps they share."""
    out = []
    for method in METHODS:
        recorded_path = Path(records) / "runs" / f"{task}-{method}" / "log.csv"
        now_path = Path(runs) / f"{task}-{method}" / "log.csv"
        if not (recorded_path.is_file() and now_path.is_file()):
            continue
        recorded = {int(r["step"]): r for r in read_log(recorded_path)}
        now = {int(r["step"]): r for r in read_log(now_path)}
        differ = None
        for step in sorted(set(recorded) & set(now)):
            columns = [c for c in recorded[step] if c not in TIMING_COLUMNS and recorded[step][c] != now[step].get(c)]
            if columns:
                differ = (step, columns)
                break
        last_recorded, last_now = max(recorded, default=0), max(now, default=0)
        if differ:
            out.append((method, f"differs from the record at step {differ[0]} in {', '.join(differ[1])}", False))
        elif last_now < last_recorded:
            out.append((method, f"unfinished: same as the record to step {last_now} of {last_recorded}", True))
        else:
            out.append((method, f"same as the record to step {last_recorded}", True))
    return out


def methods_to_train(runs: Path, task: str, methods) -> list[str]:
    """The ``methods`` that ``RUNS/eval/<task>.json`` holds no entry of at the table step
    (ours' last validated step in ``RUNS/<task>-ours/log.csv``); all of them without a report.
    ValueError without ours' log: the table step is unknown."""
    runs = Path(runs)
    records = Records(data=Path(), eval_data=None, runs=runs, reports=runs / "eval")   # ours' log + the report only
    step = records.table_step(task)
    if step is None:
        raise ValueError(f"no validated step in {runs / f'{task}-ours' / 'log.csv'}: the table step is unknown")
    report = records.report(task) or {"runs": []}
    held = {entry.get("method") for entry in report["runs"] if entry.get("step") == step}
    return [m for m in methods if m not in held]


def main(argv=None) -> int:
    recipe = Recipe.load()                     # the default directories
    parser = argparse.ArgumentParser(prog="python -m experiments.restore", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("tasks", nargs="+", metavar="TASK", choices=TASK_NAMES)
    parser.add_argument("--records", type=Path, default=Path("experiments/records"))
    parser.add_argument("--runs", type=Path, default=recipe.runs)
    parser.add_argument("--data", type=Path, default=recipe.data, help="training + validation splits")
    parser.add_argument("--eval-data", type=Path, default=recipe.eval_data, help="evaluation splits")
    parser.add_argument("--check-data", action="store_true",
                        help="compare the splits that exist with their records; exit 1 if one differs")
    parser.add_argument("--check-runs", action="store_true",
                        help="compare the runs' log.csv with their records; exit 1 if one differs")
    parser.add_argument("--to-train", metavar="METHODS",
                        help="print (only) which of these space-separated methods the report lacks at the table step")
    args = parser.parse_args(argv)
    if args.to_train is not None:
        try:
            for task in args.tasks:
                print(" ".join(methods_to_train(args.runs, task, args.to_train.split())))
        except ValueError as exc:
            parser.error(str(exc))
        return 0
    if not args.records.is_dir():
        parser.error(f"no records directory at {args.records}")
    ok = True
    for task in args.tasks:
        for path in restore_run_files(args.records, args.runs, task):
            print(f"restored {path}")
        if args.check_data:
            for use, split, verdict, fine in check_splits(args.records, args.data, args.eval_data, task):
                root = args.eval_data if use == "evaluation" else args.data
                print(f"{task} {use} split {split_dir(root, task, split)}: {verdict}")
                ok = ok and fine
        if args.check_runs:
            for method, verdict, fine in check_runs(args.records, args.runs, task):
                print(f"{task} run {args.runs / f'{task}-{method}'}: {verdict}")
                ok = ok and fine
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
