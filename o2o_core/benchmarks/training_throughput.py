"""Training throughput (samples/s) of a preset, measured by the real training loop.

    python -m o2o_core.benchmarks.training_throughput --presets small paper --steps 12 [--device cpu] [--amp bf16]

Writes a synthetic dataset with the paper's cloud sizes (n = 10000 scan points, m = 1000
object points; training subsamples them to each preset's sizes, as with real data), runs
``o2o train``'s loop for ``--steps`` steps at batch 32 and reports the median of the
per-step samples/s after ``--warmup`` steps (data loading included, validation and
checkpoints excluded).  Numbers go into docs/PERFORMANCE.md with the command line.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np


def measure(preset: str, method: str = "ours", steps: int = 12, warmup: int = 2, batch_size: int = 32,
            device: str = "auto", threads: int | None = None, amp: str = "none", data_dir=None) -> dict:
    """Median samples/s of ``steps`` training steps (the first ``warmup`` are dropped)."""
    from o2o_core.data import TrialDataset
    from o2o_core.training.config import TrainConfig
    from o2o_core.training.logger import read_log
    from o2o_core.training.synthetic import write_synthetic_split
    from o2o_core.training.trainer import train

    if steps <= warmup:
        raise ValueError(f"--steps ({steps}) must exceed --warmup ({warmup})")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(data_dir or tmp)
        split = root / "placement" / "train_cat_train_shape"
        if not split.exists():
            write_synthetic_split(root, "placement", "train_cat_train_shape", scans=8, trials_per_scan=16,
                                  n=10000, m=1000, seed=0)
        config = TrainConfig(task="placement", method=method, preset=preset, steps=steps, batch_size=batch_size,
                             log_every=1, val_every=0, checkpoint_every=0, device=device, threads=threads, amp=amp)
        result = train(config, TrialDataset(split), Path(tmp) / "run", progress=False, tensorboard=False)
        rates = [r["samples_per_s"] for r in read_log(Path(tmp) / "run" / "log.csv")][warmup:]
    return {"preset": preset, "method": method, "batch_size": batch_size, "steps_timed": len(rates),
            "samples_per_s_median": float(np.median(rates)), "samples_per_s_min": float(np.min(rates)),
            "samples_per_s_max": float(np.max(rates)), "device": device, "amp": amp,
            "threads": threads, "hardware": result.get("hardware")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=["small", "paper"], choices=("small", "paper"))
    parser.add_argument("--methods", nargs="+", default=["ours"])
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--amp", default="none", choices=("none", "bf16"))
    parser.add_argument("--out", help="also write the results as JSON here")
    args = parser.parse_args(argv)
    results = []
    for preset in args.presets:
        for method in args.methods:
            r = measure(preset, method, args.steps, args.warmup, args.batch_size, args.device, args.threads, args.amp)
            results.append(r)
            print(f"{preset:6s} {method:10s} batch {r['batch_size']}: {r['samples_per_s_median']:.1f} samples/s "
                  f"(median of {r['steps_timed']} steps, min {r['samples_per_s_min']:.1f}, max {r['samples_per_s_max']:.1f}; "
                  f"{r['hardware']['device_name']}, {r['hardware']['threads']} threads, amp {r['amp']})", flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
