"""The results run's small records: what docs/RESULTS.md's tables, ``docs/results/summary.json``
and the learning-curve figures are built from, and the copy that collects them.

    python -m experiments.records_io --data data --eval-data data-eval --runs runs \\
        --out experiments/records [TASK...]

Layout of a records directory (``experiments/records/``), the run's own layout minus
everything large (shards, weights, optimiser state, TensorBoard files)::

    data/<task>/<split>/manifest.json        training split (train_cat_train_shape, seed 0) and
                                             validation split(s) (seed 1) of o2o datagen
    data-eval/<task>/<split>/manifest.json   evaluation splits (train_cat_test_shape, test_cat; seed 2)
    runs/<task>-<method>/log.csv             o2o train's log (o2o_core.training.logger)
    runs/<task>-<method>/checkpoint.json     sidecar of the run's last checkpoint: model and train
                                             config, data digest, hardware, source commit
    eval/<task>.json  or  eval/<task>.json.gz
                                             o2o eval --out report (o2o_core.evaluation.report) with
                                             per-trial scores; gzip'd when larger than 2 MiB
    eval/shipped/<task>-<sha12>.json[.gz]    the same of the weights shipped before this run's,
                                             scored on this run's evaluation splits (sha12: the
                                             first 12 hex digits of their sha256)
    figures/<task>-ours/<kind>-<split>.png   o2o eval --figures of ours (kind: heatmaps,
                                             sensitivity), drawn by the evaluation of the report

The copy is idempotent: a file is written only when its content changed, and a report
that switches between plain and gzip'd form leaves no stale twin behind.  A split's record
stays as it is when the split on disk holds the same trials
(``o2o_core.data.manifest.data_differences``) or a part of them (``part_of``): a split
regenerated after its data were lost differs only in its timings, and the record keeps
those of the run that made the results, also while the split is being made again.  :class:`Records`
reads either such a directory or the run's directories themselves.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

from experiments.recipe import Recipe
from o2o_core.data.manifest import data_differences, part_of
from o2o_core.data.schema import MANIFEST_NAME, split_dir
from o2o_core.data.splits import EVAL_SPLITS, TRAIN_SPLIT
from o2o_core.evaluation.report import read_report, report_bytes
from o2o_core.methods import METHODS
from o2o_core.platform.provenance import portable_path
from o2o_core.tasks import TASK_NAMES
from o2o_core.training.convergence import validation_points
from o2o_core.training.logger import read_log

#: Files a run directory contributes to the records (never weights or optimiser state).
RUN_FILES: tuple[str, ...] = ("log.csv", "checkpoint.json")
#: Figures of a task's evaluation that the records keep: ``o2o eval --figures`` of ours.
FIGURE_KINDS: tuple[str, ...] = ("heatmaps", "sensitivity")
#: Reports larger than this are stored gzip'd.
GZIP_ABOVE = 2 * 1024 * 1024


def report_path(eval_dir: Path, name: str) -> Path | None:
    """``eval_dir/<name>.json`` or ``.json.gz``, whichever exists (ValueError if both do)."""
    found = [p for p in (eval_dir / f"{name}.json", eval_dir / f"{name}.json.gz") if p.is_file()]
    if len(found) > 1:
        raise ValueError(f"both {found[0]} and {found[1]} exist; keep one")
    return found[0] if found else None


@dataclass(frozen=True)
class Records:
    """Where the records of a results run are: a records directory or the run's own directories.

    ``data``: training and validation splits; ``eval_data``: evaluation splits (None: none);
    ``runs``: ``<task>-<method>/`` run directories; ``reports``: either a directory holding
    ``<task>.json[.gz]`` or explicit report files; ``figures``: ``<task>-ours/`` figure
    directories (None: ``runs/figures``, where the run's ``o2o eval --figures`` writes them).
    """

    data: Path
    eval_data: Path | None
    runs: Path
    reports: Path | tuple[Path, ...]
    figures: Path | None = None

    @classmethod
    def at(cls, root: str | Path) -> Records:
        """The records directory ``root`` (layout in the module docstring)."""
        root = Path(root)
        return cls(root / "data", root / "data-eval", root / "runs", root / "eval", root / "figures")

    def splits(self, task: str) -> list[tuple[str, str, dict]]:
        """``(use, split, manifest)`` of every split of ``task`` on record; use is
        ``training``, ``validation`` or ``evaluation``."""
        sources = [(self.data, TRAIN_SPLIT, "training")] + [(self.data, s, "validation") for s in EVAL_SPLITS]
        if self.eval_data is not None:
            sources += [(self.eval_data, s, "evaluation") for s in EVAL_SPLITS]
        out = []
        for root, split, use in sources:
            path = split_dir(root, task, split) / MANIFEST_NAME
            if path.is_file():
                out.append((use, split, json.loads(path.read_text())))
        return out

    def figure(self, task: str, kind: str, split: str) -> Path | None:
        """Ours' evaluation figure ``kind`` (FIGURE_KINDS) of ``split``, None when there is none."""
        base = self.figures if self.figures is not None else self.runs / "figures"
        path = base / f"{task}-ours" / f"{kind}-{split}.png"
        return path if path.is_file() else None

    def run_dir(self, task: str, method: str) -> Path:
        """``RUNS/<task>-<method>``."""
        return self.runs / f"{task}-{method}"

    def log(self, task: str, method: str) -> list[dict]:
        """Rows of the run's log.csv (floats; empty cells as nan), [] without a log."""
        path = self.run_dir(task, method) / "log.csv"
        if not path.is_file():
            return []
        return [{k: (math.nan if v is None else v) for k, v in row.items()} for row in read_log(path)]

    def checkpoint(self, task: str, method: str) -> dict | None:
        """The run's checkpoint.json (not verified against weights: records hold none)."""
        path = self.run_dir(task, method) / "checkpoint.json"
        return json.loads(path.read_text()) if path.is_file() else None

    def threads(self, task: str, method: str) -> int | None:
        """Torch threads the run trained with: ``--threads`` of its train config, else the
        thread count its hardware record saw; None without a checkpoint.json."""
        meta = self.checkpoint(task, method)
        if meta is None:
            return None
        extra = meta.get("extra") or {}
        threads = (extra.get("train_config") or {}).get("threads") or (extra.get("hardware") or {}).get("threads")
        return int(threads) if threads else None

    def table_step(self, task: str) -> int | None:
        """Ours' last validated step (where the others stop and every table is taken); None
        without ours' log."""
        path = self.run_dir(task, "ours") / "log.csv"
        if not path.is_file():
            return None
        try:
            steps, _ = validation_points(path)
        except ValueError:
            return None
        return int(steps[-1])

    def shipped_report(self, task: str, sha256: str) -> dict | None:
        """The report that scored the shipped weights of ``task`` whose sha256 is ``sha256`` on
        this run's evaluation splits (``eval/shipped/<task>-<sha12>.json[.gz]``), None when
        there is none or the reports are explicit files."""
        if not isinstance(self.reports, Path):
            return None
        path = report_path(self.reports / "shipped", f"{task}-{sha256[:12]}")
        return None if path is None else read_report(path)

    def report(self, task: str) -> dict | None:
        """The evaluation report of ``task``, None when there is none."""
        if isinstance(self.reports, Path):
            path = report_path(self.reports, task)
            return None if path is None else read_report(path)
        found = [r for r in map(read_report, self.reports) if r.get("task") == task]
        if len(found) > 1:
            raise ValueError(f"more than one report of task {task} among {', '.join(map(str, self.reports))}")
        return found[0] if found else None


def cpu_hours(rows: list[dict], step: int, threads: int | None) -> float:
    """Training CPU-hours to ``step``: ``wall_s`` of that log row x threads / 3600 (nan if
    the row, its wall time or the thread count is missing)."""
    walls = [r["wall_s"] for r in rows if int(r["step"]) == step and not math.isnan(r["wall_s"])]
    if not walls or not threads:
        return math.nan
    return walls[-1] * threads / 3600.0


def _write(dest: Path, data: bytes) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.tmp")
    tmp.write_bytes(data)
    tmp.replace(dest)


def _copy(src: Path, dest: Path) -> bool:
    """Copy ``src`` to ``dest`` unless ``dest`` already holds the same bytes; True if written."""
    data = src.read_bytes()
    if dest.is_file() and dest.read_bytes() == data:
        return False
    _write(dest, data)
    return True


def _record_stands(manifest: Path, record: Path) -> bool:
    """``record`` exists and ``manifest`` describes its trials again (timings aside) or a part
    of them being made again: the record is kept."""
    if not record.is_file():
        return False
    recorded, now = json.loads(record.read_text()), json.loads(manifest.read_text())
    return not data_differences(recorded, now) or part_of(recorded, now)


def portable_report(report, root: Path | None = None):
    """``report`` (parsed JSON) with every absolute path below ``root`` (default: the working
    directory) made relative to it: the checkpoints and splits it names, as they lie in a clone."""
    if isinstance(report, dict):
        return {k: portable_report(v, root) for k, v in report.items()}
    if isinstance(report, list):
        return [portable_report(v, root) for v in report]
    if isinstance(report, str) and report.startswith("/"):
        return portable_path(report, root)
    return report


def _copy_report(src: Path, eval_dir: Path, name: str, gzip_above: int) -> list[Path]:
    """Store report ``src`` as ``eval_dir/<name>.json``, or ``.json.gz`` (gzip without a name
    or time stamp, so equal reports give equal bytes) when larger than ``gzip_above`` bytes;
    removes the other form.  The paths it names are made relative to the working directory
    (:func:`portable_report`).  Returns the paths written or removed."""
    portable = portable_report(read_report(src))
    data = report_bytes(portable, gzipped=False)      # as o2o eval writes it
    plain, packed = eval_dir / f"{name}.json", eval_dir / f"{name}.json.gz"
    changed = []
    if len(data) > gzip_above:
        if not (packed.is_file() and read_report(packed) == portable):
            _write(packed, report_bytes(data, gzipped=True))
            changed.append(packed)
        stale = plain
    else:
        if not (plain.is_file() and plain.read_bytes() == data):
            _write(plain, data)
            changed.append(plain)
        stale = packed
    if stale.exists():
        stale.unlink()
        changed.append(stale)
    return changed


def copy_records(data: Path, eval_data: Path, runs: Path, out: Path, tasks=TASK_NAMES,
                 gzip_above: int = GZIP_ABOVE) -> list[Path]:
    """Copy the records of ``tasks`` that exist under the run's directories into ``out``.

    ``data``, ``eval_data``: o2o datagen ``--out`` directories (training + validation,
    evaluation); ``runs``: the runs directory (``<task>-<method>/``, ``eval/<task>.json`` and
    ``eval/shipped/<task>-<sha12>.json``, written by ``experiments/pipeline.sh score-shipped``).
    Only manifests, log.csv, checkpoint.json, reports and ours' evaluation figures
    (``runs/figures/<task>-ours/<kind>-<split>.png``) are read; nothing else is copied.
    Returns the paths in ``out`` that were written or removed (empty on a rerun).
    """
    data, eval_data, runs, out = map(Path, (data, eval_data, runs, out))
    changed: list[Path] = []
    for task in tasks:
        for src_root, dest_root, splits in ((data, out / "data", (TRAIN_SPLIT, *EVAL_SPLITS)),
                                            (eval_data, out / "data-eval", EVAL_SPLITS)):
            for split in splits:
                src = split_dir(src_root, task, split) / MANIFEST_NAME
                dest = split_dir(dest_root, task, split) / MANIFEST_NAME
                if src.is_file() and not _record_stands(src, dest) and _copy(src, dest):
                    changed.append(dest)
        for method in METHODS:
            for name in RUN_FILES:
                src, dest = runs / f"{task}-{method}" / name, out / "runs" / f"{task}-{method}" / name
                if src.is_file() and _copy(src, dest):
                    changed.append(dest)
        src = report_path(runs / "eval", task)
        if src is not None:
            changed += _copy_report(src, out / "eval", task, gzip_above)
        for src in sorted((runs / "eval" / "shipped").glob(f"{task}-*.json")):
            changed += _copy_report(src, out / "eval" / "shipped", src.name[:-len(".json")], gzip_above)
        for kind in FIGURE_KINDS:
            for split in EVAL_SPLITS:
                name = Path(f"{task}-ours") / f"{kind}-{split}.png"
                src, dest = runs / "figures" / name, out / "figures" / name
                if src.is_file() and _copy(src, dest):
                    changed.append(dest)
    return changed


def main(argv=None) -> int:
    recipe = Recipe.load()                     # the default directories
    parser = argparse.ArgumentParser(prog="python -m experiments.records_io", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("tasks", nargs="*", metavar="TASK", help=f"default: all ({' '.join(TASK_NAMES)})")
    parser.add_argument("--data", type=Path, default=recipe.data, help="training + validation splits")
    parser.add_argument("--eval-data", type=Path, default=recipe.eval_data, help="evaluation splits")
    parser.add_argument("--runs", type=Path, default=recipe.runs, help="run directories and eval/ reports")
    parser.add_argument("--out", type=Path, default=Path("experiments/records"))
    parser.add_argument("--gzip-above", type=int, default=GZIP_ABOVE, help="bytes (default 2 MiB)")
    args = parser.parse_args(argv)
    unknown = [t for t in args.tasks if t not in TASK_NAMES]
    if unknown:
        parser.error(f"unknown task(s) {', '.join(unknown)}; expected {', '.join(TASK_NAMES)}")
    changed = copy_records(args.data, args.eval_data, args.runs, args.out, args.tasks or TASK_NAMES,
                           args.gzip_above)
    for path in changed:
        print(f"{'updated' if path.exists() else 'removed'} {path}")
    print(f"records: {len(changed)} file(s) changed under {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
