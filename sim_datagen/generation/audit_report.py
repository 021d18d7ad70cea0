"""Markdown tables of label audits: ``python -m sim_datagen.generation.audit_report DIR``.

Reads every ``audit-*.json`` that ``o2o audit --out DIR`` wrote and prints one row per
audit (agreement with its 95 % interval, both positive rates next to the paper's, the
kinds of disagreement, seconds), then one row per scene category.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from o2o_core.evaluation.metrics import wilson_interval

#: Positive rates the paper reports for random sampling (O2O-Afford, CoRL 2021, appendix):
#: pushing is the lowest, placement the highest; the other two lie between.
PAPER_POSITIVE = {"pushing": "7.4 %", "placement": "41.2 %", "fitting": "between", "stacking": "between"}


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def audit_row(r: dict) -> str:
    lo, hi = r.get("agreement_95") or wilson_interval(r["trials"] - r["disagreeing"], r["trials"])
    kinds = ", ".join(f"{k} x{v}" for k, v in sorted(r["disagreement_kinds"].items())) or "-"
    cells = [r["task"], r["split"], str(r["trials"]), str(r["scenes"]),
             f"{r['agreement']:.3f} ({lo:.3f}-{hi:.3f})", _pct(r["positive_rate"]),
             _pct(r["positive_rate_slow"]), PAPER_POSITIVE.get(r["task"], "-"),
             f"{r['discarded_fast']} / {r['discarded_slow']}", kinds,
             f"{r['fast_s']:.0f} / {r['slow_s']:.0f} / {r['wall_s']:.0f} ({r['workers']} w)"]
    return "| " + " | ".join(cells) + " |"


HEADER = ("| task | split | trials | scenes | agreement (95 %) | positive fast | positive slow | paper | "
          "discarded fast / slow | disagreements fast->slow | fast / slow / wall s |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")


def category_rows(r: dict) -> list[str]:
    return [f"| {r['task']} | {name} | {row['trials']} | {_pct(row['positive_rate'])} | "
            f"{_pct(row['positive_rate_slow'])} | {row['agreement']:.2f} |"
            for name, row in r["scene_categories"].items()]


CATEGORY_HEADER = ("| task | scene category | trials | positive fast | positive slow | agreement |\n"
                   "|---|---|---|---|---|---|")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", help="the --out directory of o2o audit")
    args = parser.parse_args(argv)
    paths = sorted(Path(args.dir).glob("audit-*.json"))
    if not paths:
        raise SystemExit(f"no audit-*.json under {args.dir}")
    results = [json.loads(p.read_text())["result"] for p in paths]
    print(HEADER)
    for r in results:
        print(audit_row(r))
    print()
    print(CATEGORY_HEADER)
    for r in results:
        print("\n".join(category_rows(r)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
