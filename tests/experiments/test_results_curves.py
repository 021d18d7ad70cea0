"""Learning-curve figures (experiments.curves_plot) from the run's records."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.results_fixtures import make_run

from experiments.curves_plot import main, validation_curve
from experiments.records_io import Records, copy_records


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


def test_points_with_a_recorded_bootstrap_error_carry_error_bars(records, tmp_path, monkeypatch):
    """A log with val_ap_se: each such point gets a +-1 standard error bar (AP points), on
    both panels; the logs before the column (the fixture's others) draw no bar."""
    import csv

    import matplotlib.axes

    from experiments.curves_plot import plot_task

    root, _ = records
    log = root / "runs" / "fitting-ours" / "log.csv"
    with open(log, newline="") as f:
        rows = list(csv.DictReader(f))
    errors = {}
    for i, row in enumerate(rows):
        if row["val_ap"] and i % 2:                           # every other validation: an error on record
            errors[int(row["step"])] = row["val_ap_se"] = f"{0.01 + 0.001 * i:.4f}"
    with open(log, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) + (["val_ap_se"] if "val_ap_se" not in rows[0] else []))
        writer.writeheader()
        writer.writerows(rows)
    curve = validation_curve(Records.at(root), "fitting", "ours")
    have = np.isfinite(curve["ap_se"])
    assert {int(s): e for s, e in zip(curve["step"][have], curve["ap_se"][have])} == pytest.approx(
        {s: float(e) for s, e in errors.items()})
    drawn = []
    real = matplotlib.axes.Axes.errorbar
    monkeypatch.setattr(matplotlib.axes.Axes, "errorbar",
                        lambda self, x, y, yerr=None, **kw: drawn.append((list(x), list(yerr))) or real(
                            self, x, y, yerr=yerr, **kw))
    assert plot_task(Records.at(root), "fitting", tmp_path / "f.png").is_file()
    assert len(drawn) == 2                                      # ours only, step and CPU-hour panels
    assert drawn[0][0] == sorted(errors) and drawn[0][1] == pytest.approx([100 * float(errors[s]) for s in sorted(errors)])
    assert drawn[1][1] == drawn[0][1]
    drawn.clear()
    assert plot_task(Records.at(root), "placement", tmp_path / "p.png").is_file() and drawn == []


def test_logs_with_their_validation_auc_get_an_auc_panel_and_older_logs_keep_two(records, tmp_path, monkeypatch):
    """A log with val_auc: validation_curve reads it and the figure gains a third panel whose
    line is that run's AUC (percent) by step; a task whose logs have none keeps two panels."""
    import csv

    import matplotlib.figure

    from experiments.curves_plot import plot_task

    root, _ = records
    log = root / "runs" / "fitting-ours" / "log.csv"
    with open(log, newline="") as f:
        rows = list(csv.DictReader(f))
    aucs = {}
    for i, row in enumerate(rows):
        row["val_auc"] = ""
        if row["val_ap"]:
            aucs[int(row["step"])] = row["val_auc"] = f"{0.7 + 0.01 * i:.4f}"
    with open(log, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    curve = validation_curve(Records.at(root), "fitting", "ours")
    assert dict(zip(curve["step"].tolist(), curve["auc"].tolist())) == pytest.approx(
        {s: float(a) for s, a in aucs.items()})
    assert np.isnan(validation_curve(Records.at(root), "fitting", "b-bbox")["auc"]).all()
    saved = []
    real = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda self, *a, **k: saved.append(
        [[(np.asarray(line.get_xdata()).tolist(), np.asarray(line.get_ydata()).tolist()) for line in ax.get_lines()]
         for ax in self.axes])
        or real(self, *a, **k))
    plot_task(Records.at(root), "fitting", tmp_path / "f.png")
    plot_task(Records.at(root), "placement", tmp_path / "p.png")
    fitting, placement = saved
    assert len(fitting) == 3 and len(placement) == 2
    (steps, values), = fitting[2]                                      # ours alone has an AUC
    assert steps == sorted(aucs) and values == pytest.approx([100 * float(aucs[s]) for s in sorted(aucs)])
