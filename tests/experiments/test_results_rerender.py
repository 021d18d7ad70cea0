"""The committed results files are what the renderers make of experiments/records today.

The learning-curve PNGs are rendered again from the committed records into a temporary
directory and compared byte for byte with docs/results/ (matplotlib's Agg PNGs carry no
time stamp), so a record moved, lost or edited, or a plot that changed, fails here; the
records must hold every task's report (a moved records directory fails, never skips).
docs/results/summary.json is checked the same way by test_results_summary.py and
docs/RESULTS.md by test_results_page.py (``--check``).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.curves_plot import main as curves_main
from experiments.records_io import Records

REPO = Path(__file__).resolve().parents[2]
RECORDS = REPO / "experiments" / "records"
RESULTS = REPO / "docs" / "results"


def test_the_records_hold_every_evaluated_task():
    records = Records.at(RECORDS)
    assert all(records.report(task) is not None for task in ("placement", "stacking", "fitting", "pushing"))


@pytest.mark.slow
def test_learning_curve_figures_rerender_byte_identical(tmp_path):
    assert curves_main(["--records", str(RECORDS), "--out", str(tmp_path)]) == 0
    made = sorted(p.name for p in tmp_path.glob("*-learning-curves.png"))
    assert made == sorted(p.name for p in RESULTS.glob("*-learning-curves.png")) and len(made) == 4
    differ = [name for name in made if (tmp_path / name).read_bytes() != (RESULTS / name).read_bytes()]
    assert not differ, f"{differ} differ from their rendering; run experiments/pipeline.sh figures"
