"""Ship a trained run as the default weights ``o2o_core/weights/<task>.safetensors`` + ``.json``.

    python -m experiments.ship --run runs/placement-ours --report runs/eval/placement.json \
        [--shipped-report runs/eval/placement-shipped.json] [--force] --dest o2o_core/weights
    python -m experiments.ship --run RUN --print-shipped-to-beat   # their sha256, if any
    python -m experiments.ship --print-shipped TASK    # the sha256 of TASK's shipped weights

The checkpoint is loaded (sha256-verified, no unpickling) and saved again under the task's
name, so its JSON names the right weights file; the JSON keeps the run's training facts
(``extra``: config, data sizes, step, hardware) and adds the run's evaluation metrics from
the report, when one is given.  ``Predictor.default(task)`` loads the result.

Shipping never makes the defaults worse by accident.  Where ``dest`` already holds other
weights for the task, the new run must beat them: some report (``--report`` or a
``--shipped-report``) must have scored the weights now shipped (an entry with their
``weights_sha256``) on the same trials as the new run (the same splits, with the same
trial and positive counts), and the new run's AP must be higher on every split.  Otherwise
nothing is written and the error says why; ``--force`` ships anyway.  Nothing is replaced
either when the new files would take ``dest`` over its size budget.  Shipping the weights
that are already shipped, with the metrics their JSON already records, writes nothing (a
rerun of the pipeline leaves the files as they were).

The score calibration (``<task>.calibration.json``, docs/calibration.md) follows the
weights: a run's own sidecar (``RUN/checkpoint.calibration.json``, from ``o2o calibrate
--run RUN``) is shipped with them; without one, the sidecar of the weights replaced is
removed, since it no longer fits them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import tempfile
from pathlib import Path

from o2o_core.evaluation.report import read_report
from o2o_core.inference.calibration import (
    SIDECAR_SUFFIX,
    load_calibration,
    save_calibration,
    sidecar_path,
)
from o2o_core.platform.provenance import portable_path
from o2o_core.tasks import TASK_NAMES

#: o2o_core/weights (all four tasks together) may hold at most this many bytes, so the
#: repository stays small enough to clone quickly.
WEIGHTS_BUDGET_BYTES = 30 * 2**20


class ShipRefused(ValueError):
    """The new weights would replace better (or unscored) shipped weights, or bust the budget."""


def _entries(reports) -> list[dict]:
    """Every run entry of the given ``o2o eval`` report files, in order."""
    return [entry for report in reports for entry in read_report(report)["runs"]]


def _shipped_sha256(dest: Path, task: str) -> str | None:
    """The sha256 of the weights ``dest`` ships for ``task`` (from their JSON), or None."""
    meta = dest / f"{task}.json"
    if not meta.is_file() or not (dest / f"{task}.safetensors").is_file():
        return None
    return json.loads(meta.read_text()).get("weights_sha256")


def _same_weights(shipped: Path, model) -> bool:
    """Whether the shipped checkpoint holds exactly ``model``'s tensors (re-shipping a run:
    the re-saved file's bytes, hence its sha256, can differ from the run's checkpoint)."""
    import torch

    from o2o_core.models.checkpoint import load_checkpoint

    try:
        old, _ = load_checkpoint(str(shipped))
    except (ValueError, OSError, RuntimeError):   # unreadable or of another model version
        return False
    a, b = old.state_dict(), model.state_dict()
    return a.keys() == b.keys() and all(a[k].shape == b[k].shape and torch.equal(a[k], b[k]) for k in a)


def _shipped_evaluation(dest: Path, task: str) -> dict | None:
    """The per-split metrics the shipped JSON of ``task`` records (None without any)."""
    return json.loads((dest / f"{task}.json").read_text()).get("extra", {}).get("evaluation")


def _scores(entry: dict) -> dict[str, tuple[float, int, int]]:
    """split -> (AP, trials, positives) of one report entry."""
    return {split: (m["ap"], m["count"], m["positives"]) for split, m in entry["metrics"].items()}


def check_improves(new: dict, shipped: dict) -> None:
    """Raise :class:`ShipRefused` unless ``new`` (a report entry) has the higher AP on every split
    ``shipped`` was scored on, over the same trials."""
    new_scores, old_scores = _scores(new), _scores(shipped)
    if set(new_scores) != set(old_scores):
        raise ShipRefused(f"the weights now shipped were scored on {sorted(old_scores)}, the new run on "
                          f"{sorted(new_scores)}: score both on the same splits")
    for split in sorted(new_scores):
        (ap_new, n_new, p_new), (ap_old, n_old, p_old) = new_scores[split], old_scores[split]
        if (n_new, p_new) != (n_old, p_old):
            raise ShipRefused(f"{split}: the new run was scored on {n_new} trials ({p_new} positive), the weights "
                              f"now shipped on {n_old} ({p_old}): score both on the same trials")
        if not ap_new > ap_old:
            raise ShipRefused(f"{split}: the new run's AP {100 * ap_new:.1f} is not above the shipped weights' "
                              f"{100 * ap_old:.1f}; nothing shipped (--force ships anyway)")


def ship(run: str | Path, dest: str | Path, report: str | Path | None = None,
         shipped_reports=(), force: bool = False) -> Path:
    """Write ``dest/<task>.safetensors`` + ``.json`` from ``run``; returns the weights path.

    Raises :class:`ShipRefused` (nothing written) where the new run does not beat the weights
    ``dest`` ships for the task (see the module docstring) and ``force`` is off, or where the
    new files would take ``dest`` over :data:`WEIGHTS_BUDGET_BYTES`.
    """
    from o2o_core.models.checkpoint import load_checkpoint, save_checkpoint

    run, dest = Path(run), Path(dest)
    checkpoint = run / "checkpoint.safetensors" if run.is_dir() else run
    model, meta = load_checkpoint(str(checkpoint))
    task = model.config["task"]
    extra = dict(meta.get("extra") or {})
    extra["source_run"] = portable_path(run)
    entry = None
    if report is not None:
        matches = [r for r in _entries([report]) if r.get("weights_sha256") == meta["weights_sha256"]
                   or Path(r["checkpoint"]).resolve() == checkpoint.resolve()]
        if not matches:
            raise ValueError(f"report {report} has no evaluation of {checkpoint}")
        entry = matches[-1]
        extra["evaluation"] = {split: {k: m[k] for k in ("ap", "f_score", "count", "positives")}
                               for split, m in entry["metrics"].items()}
    shipped = _shipped_sha256(dest, task)
    same = shipped is not None and _same_weights(dest / f"{task}.safetensors", model)
    if same and not force and (entry is None or _shipped_evaluation(dest, task) == extra.get("evaluation")):
        return dest / f"{task}.safetensors"          # already shipped, with these metrics: nothing to write
    if not force and shipped is not None and not same:
        if entry is None:
            raise ShipRefused(f"{dest} already ships {task} weights: pass --report with this run's evaluation "
                              f"(and --shipped-report with theirs) to show it beats them, or --force")
        scored = [r for r in _entries([report, *shipped_reports]) if r.get("weights_sha256") == shipped]
        if not scored:
            raise ShipRefused(f"no report scores the {task} weights now shipped (sha256 {shipped[:12]}...): "
                              f"evaluate a copy of them on the same splits (o2o eval --runs COPY --out R) and pass "
                              f"--shipped-report R, or --force")
        check_improves(entry, scored[-1])
    dest.mkdir(parents=True, exist_ok=True)
    calibration = sidecar_path(checkpoint)            # the run's own, fitted for these weights
    shipped_calibration = dest / f"{task}{SIDECAR_SUFFIX}"
    with tempfile.TemporaryDirectory(dir=dest, prefix=".ship-") as staging:
        weights, meta_path = save_checkpoint(Path(staging) / task, model, extra)
        replaced = {weights.name, meta_path.name, shipped_calibration.name}
        total = sum(f.stat().st_size for f in dest.iterdir() if f.is_file() and f.name not in replaced)
        total += weights.stat().st_size + meta_path.stat().st_size
        if calibration.is_file():
            total += calibration.stat().st_size
        if total > WEIGHTS_BUDGET_BYTES:
            raise ShipRefused(f"{dest} would hold {total / 2**20:.1f} MiB, over the "
                              f"{WEIGHTS_BUDGET_BYTES / 2**20:.0f} MiB budget; nothing shipped")
        for staged in (weights, meta_path):   # the weights first: the JSON names and checks them
            os.replace(staged, dest / staged.name)
    _ship_calibration(calibration, shipped_calibration,
                      json.loads((dest / meta_path.name).read_text())["weights_sha256"])
    return dest / weights.name


def _ship_calibration(run_sidecar: Path, shipped: Path, shipped_sha256: str) -> None:
    """The shipped weights' score calibration follows them: the run's sidecar (fitted for the
    shipped weights) replaces the old one; without one the old sidecar, fitted for the weights
    just replaced, is removed (the Predictor would refuse it) and the scores are raw until
    ``o2o calibrate`` fits them again (docs/calibration.md).  The copy names the shipped
    file's sha256 (the same tensors, saved again under the task's name)."""
    if run_sidecar.is_file():
        calibration = load_calibration(run_sidecar)
        save_calibration(dataclasses.replace(calibration, weights_sha256=shipped_sha256), shipped)
        print(f"shipped the run's score calibration {run_sidecar} as {shipped}")
    elif shipped.is_file():
        shipped.unlink()
        print(f"removed {shipped}: it calibrated the weights just replaced; fit the new ones with "
              f"o2o calibrate --weights {shipped.with_name(shipped.name.replace(SIDECAR_SUFFIX, '.safetensors'))}")


def shipped_to_beat(run: str | Path, dest: str | Path) -> str | None:
    """The sha256 of the weights ``dest`` ships for ``run``'s task where shipping ``run`` would
    replace other tensors (so they need a score to compare with); None where there are none
    or they are ``run``'s own."""
    from o2o_core.models.checkpoint import load_checkpoint

    run, dest = Path(run), Path(dest)
    model, _ = load_checkpoint(str(run / "checkpoint.safetensors" if run.is_dir() else run))
    task = model.config["task"]
    shipped = _shipped_sha256(dest, task)
    return None if shipped is None or _same_weights(dest / f"{task}.safetensors", model) else shipped


def copy_shipped(task: str, dest: str | Path, to: str | Path) -> Path | None:
    """Copy the weights ``dest`` ships for ``task`` (+ JSON) into ``to``, so that they can be
    scored after shipping replaced them; returns the copy's weights path, or None."""
    dest, to = Path(dest), Path(to)
    if _shipped_sha256(dest, task) is None:
        return None
    to.mkdir(parents=True, exist_ok=True)
    for suffix in (".safetensors", ".json"):
        shutil.copy2(dest / f"{task}{suffix}", to / f"{task}{suffix}")
    return to / f"{task}.safetensors"


def main(argv=None) -> int:
    from o2o_core.models.checkpoint import SHIPPED_WEIGHTS_DIR

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", help="training run directory or checkpoint .safetensors (required but with "
                        "--print-shipped)")
    parser.add_argument("--dest", default=str(SHIPPED_WEIGHTS_DIR))
    parser.add_argument("--report", help="o2o eval --out report with this run's metrics")
    parser.add_argument("--shipped-report", action="append", default=[], metavar="REPORT",
                        help="an o2o eval report that scored the weights now shipped (repeatable)")
    parser.add_argument("--force", action="store_true", help="ship even where the new run does not beat "
                        "the weights now shipped, or nothing shows that it does")
    parser.add_argument("--print-shipped-to-beat", action="store_true", help="print the sha256 of the weights "
                        "now shipped for the run's task if shipping the run would replace them (nothing if not), "
                        "and ship nothing")
    parser.add_argument("--print-shipped", metavar="TASK", choices=TASK_NAMES,
                        help="print the sha256 of the weights --dest ships for TASK (nothing if none), and ship nothing")
    args = parser.parse_args(argv)
    if args.print_shipped:
        sha = _shipped_sha256(Path(args.dest), args.print_shipped)
        if sha:
            print(sha)
        return 0
    if not args.run:
        parser.error("--run is required (but with --print-shipped)")
    if args.print_shipped_to_beat:
        sha = shipped_to_beat(args.run, args.dest)
        if sha:
            print(sha)
        return 0
    dest = Path(args.dest)
    before = {f.name: f.stat().st_mtime_ns for f in dest.iterdir()} if dest.is_dir() else None
    try:
        path = ship(args.run, dest, args.report, args.shipped_report, args.force)
    except ShipRefused as exc:
        parser.exit(1, f"not shipped: {exc}\n")
    if before == {f.name: f.stat().st_mtime_ns for f in dest.iterdir()}:
        print(f"{path} already holds these weights and metrics: nothing written")
    else:
        print(f"shipped {path} ({path.stat().st_size / 2**20:.1f} MiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
