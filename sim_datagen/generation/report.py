"""Markdown table of datagen manifests: ``python -m sim_datagen.generation.report DATA_DIR``.

One row per ``<task>/<split>/manifest.json`` under DATA_DIR: trials, positive rate, the
machine rate of the latest run, per-worker steady rate, the per-trial cost breakdown and
the amortisation measurement (if the run had ``--measure-amortisation``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

COST_KEYS = ("build_call", "scan", "sample", "simulate", "setup")


def manifest_row(m: dict) -> str:
    """One markdown table row for manifest ``m``."""
    cost = m.get("cost_per_trial_s", {})
    a = m.get("amortisation") or {}
    run = next((r for r in reversed(m.get("runs", [])) if r.get("trials")), {})
    cells = [m["task"], m["split"], str(m["trials"]), f"{(m.get('positive_rate') or 0):.1%}",
             str(sum(m.get("discards", {}).values()) + sum(m.get("scene_discards", {}).values())),
             f"{run.get('trials_per_s') or 0:.2f} ({run.get('workers', '?')} w)",
             f"{m.get('trials_per_s_per_worker_excl_setup') or m.get('trials_per_s_per_worker') or 0:.2f}"]
    cells += [f"{1e3 * cost.get(k, 0):.0f}" for k in COST_KEYS]
    cells += [f"{a['speedup']:.1f}x ({a['trials']} trials, agree {a['labels_agree']:.0%})" if a else "-"]
    return "| " + " | ".join(cells) + " |"


HEADER = ("| task | split | trials | positive | discards | trials/s machine | trials/s/worker steady | "
          "build+settle ms | scan ms | sample ms | simulate ms | setup ms | snapshot speed-up |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", help="dataset root (o2o datagen --out)")
    args = parser.parse_args(argv)
    paths = sorted(Path(args.data).glob("*/*/manifest.json"))
    if not paths:
        raise SystemExit(f"no */*/manifest.json under {args.data}")
    print(HEADER)
    for path in paths:
        print(manifest_row(json.loads(path.read_text())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
