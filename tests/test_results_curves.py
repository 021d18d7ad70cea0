"""Learning-curve figures (o2o_core.evaluation.curves_plot) from the run's records."""

from __future__ import annotations

import math

import numpy as np
import pytest
from results_fixtures import make_run

from o2o_core.evaluation.curves_plot import main, validation_curve
from o2o_core.evaluation.records import Records, copy_records


@pytest.fixture
def records(tmp_path):
    truth = make_run(tmp_path / "run")
    copy_records(tmp_path / "run" / "data", tmp_path / "run" / "data-eval", tmp_path / "run" / "runs",
                 tmp_path / "records")
    return tmp_path / "records", truth


def test_curve_points_are_the_validated_rows_with_cpu_hours(records):
    root, truth = records
    rec = Records.at(root)
    for method in ("ours", "b-bbox", "ablated"):             # 2 threads; hardware record only; 1 thread
        curve = validation_curve(rec, "fitting", method)
        rows = [r for r in truth["logs"][("fitting", method)] if "val_ap" in r]
        threads = truth["threads"][("fitting", method)]
        assert curve["step"].tolist() == [r["step"] for r in rows]
        assert np.allclose(curve["ap"], [r["val_ap"] for r in rows], atol=1e-6)
        assert np.allclose(curve["cpu_hours"], [r["wall_s"] * threads / 3600 for r in rows], rtol=1e-5)
    assert validation_curve(rec, "pushing", "ours") is None


def test_a_run_without_its_checkpoint_record_has_no_cpu_hours(records):
    root, _ = records
    (root / "runs" / "fitting-b-posnor" / "checkpoint.json").unlink()
    curve = validation_curve(Records.at(root), "fitting", "b-posnor")
    assert len(curve["step"]) == 9 and all(math.isnan(h) for h in curve["cpu_hours"])


def test_one_png_per_task_with_runs(records, tmp_path, capsys):
    root, _ = records
    assert main(["--records", str(root), "--out", str(tmp_path / "fig")]) == 0
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == ["fitting-learning-curves.png",
                                                                    "placement-learning-curves.png"]
    assert "pushing: no logged run" in capsys.readouterr().out
