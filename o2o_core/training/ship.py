"""Ship a trained run as the default weights ``o2o_core/weights/<task>.safetensors`` + ``.json``.

    python -m o2o_core.training.ship --run runs/placement-ours --report runs/eval/placement.json \
        --dest o2o_core/weights

The checkpoint is loaded (sha256-verified, no unpickling) and saved again under the task's
name, so its JSON names the right weights file; the JSON keeps the run's training facts
(``extra``: config, data sizes, step, hardware) and adds the run's evaluation metrics from
the report, when one is given.  ``Predictor.default(task)`` loads the result.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

#: o2o_core/weights (all four tasks together) may hold at most this many bytes, so the
#: repository stays small enough to clone quickly.
WEIGHTS_BUDGET_BYTES = 30 * 2**20


def ship(run: str | Path, dest: str | Path, report: str | Path | None = None) -> Path:
    """Write ``dest/<task>.safetensors`` + ``.json`` from ``run``; returns the weights path."""
    from o2o_core.checkpoint import load_checkpoint, save_checkpoint

    run = Path(run)
    checkpoint = run / "checkpoint.safetensors" if run.is_dir() else run
    model, meta = load_checkpoint(str(checkpoint))
    task = model.config["task"]
    extra = dict(meta.get("extra") or {})
    extra["source_run"] = str(run)
    if report is not None:
        data = json.loads(Path(report).read_text())
        matches = [r for r in data.get("runs", []) if Path(r["checkpoint"]).resolve() == checkpoint.resolve()]
        if not matches:
            raise ValueError(f"report {report} has no evaluation of {checkpoint}")
        extra["evaluation"] = {split: {k: m[k] for k in ("ap", "f_score", "count", "positives")}
                               for split, m in matches[-1]["metrics"].items()}
    dest = Path(dest)
    weights, _ = save_checkpoint(dest / task, model, extra)
    total = sum(f.stat().st_size for f in dest.iterdir() if f.is_file())
    if total > WEIGHTS_BUDGET_BYTES:
        raise ValueError(f"{dest} now holds {total / 2**20:.1f} MiB, over the 30 MiB budget")
    return weights


def main(argv=None) -> int:
    from o2o_core.checkpoint import SHIPPED_WEIGHTS_DIR

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", required=True, help="training run directory or checkpoint .safetensors")
    parser.add_argument("--dest", default=str(SHIPPED_WEIGHTS_DIR))
    parser.add_argument("--report", help="o2o eval --out report with this run's metrics")
    args = parser.parse_args(argv)
    path = ship(args.run, args.dest, args.report)
    print(f"shipped {path} ({path.stat().st_size / 2**20:.1f} MiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
