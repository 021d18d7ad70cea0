"""Training logs: ``RUN/log.csv`` (one row per logged step) and TensorBoard under ``RUN/tb``.

CSV columns (:data:`COLUMNS`); validation columns are empty on rows without validation.
``val_ap_se`` is the bootstrap standard error of that row's ``val_ap``
(:func:`o2o_core.evaluation.metrics.bootstrap_ap_se`); a log written before it existed has no such
column, and :func:`read_log` gives its rows none (``row.get("val_ap_se")`` is None);
``val_auc`` (the validation ROC-AUC, independent of the split's positive rate) likewise.
On ``--resume`` rows after the resumed step are dropped (they belong to steps that are
trained again) and new rows are appended.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

COLUMNS: tuple[str, ...] = (
    "step", "wall_s", "lr", "loss", "accuracy", "samples_per_s",
    "val_loss", "val_accuracy", "val_ap", "val_f_score", "val_ap_se", "val_auc",
)


def read_log(path: str | Path) -> list[dict]:
    """Rows of a ``log.csv`` as dicts of floats (None for empty cells)."""
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            rows.append({k: (float(v) if v not in ("", None) else None) for k, v in row.items()})
    return rows


class TrainLogger:
    """Writes CSV rows and TensorBoard scalars; a no-op object on non-main DDP processes."""

    def __init__(self, run_dir: str | Path, start_step: int = 0, enabled: bool = True,
                 tensorboard: bool = True):
        self.enabled = enabled
        self.path = Path(run_dir) / "log.csv"
        self._tb = None
        if not enabled:
            return
        kept = []
        if start_step > 0 and self.path.exists():
            kept = [r for r in read_log(self.path) if r["step"] is not None and r["step"] <= start_step]
        with open(self.path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            writer.writeheader()
            for row in kept:
                writer.writerow({k: _cell(row.get(k)) for k in COLUMNS})
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter
            self._tb = SummaryWriter(str(Path(run_dir) / "tb"), purge_step=start_step or None)

    def log(self, step: int, **values) -> None:
        """Append one row; ``values`` keys are a subset of :data:`COLUMNS`."""
        if not self.enabled:
            return
        unknown = set(values) - set(COLUMNS)
        if unknown:
            raise ValueError(f"unknown log columns: {', '.join(sorted(unknown))}")
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=COLUMNS).writerow(
                {k: _cell(values.get(k, step if k == "step" else None)) for k in COLUMNS})
        if self._tb is not None:
            for key, value in values.items():
                if value is not None and key not in ("step", "wall_s") and math.isfinite(float(value)):
                    group = "val" if key.startswith("val_") else "train"
                    self._tb.add_scalar(f"{group}/{key.removeprefix('val_')}", float(value), step)
            self._tb.flush()

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
            self._tb = None


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value)
