"""curve_compare: validation AP within equal training-time budgets, from runs' log.csv."""

import pytest

from experiments.studies.curve_compare import ap_within, compare, main
from o2o_core.training.logger import TrainLogger


def _run(tmp_path, name, rows):
    run = tmp_path / name
    run.mkdir()
    logger = TrainLogger(run, tensorboard=False)
    for step, wall, ap in rows:
        logger.log(step, wall_s=wall, loss=0.5, **({} if ap is None else {"val_ap": ap}))
    logger.close()
    return run


def test_ap_within_equal_budgets_and_plot(tmp_path):
    slow = _run(tmp_path, "single", [(5, 10.0, None), (10, 20.0, 0.60), (20, 40.0, 0.70)])
    fast = _run(tmp_path, "grouped", [(10, 5.0, 0.55), (20, 10.0, 0.65), (40, 20.0, 0.72), (80, 40.0, 0.80),
                                      (160, 80.0, 0.85)])
    result = compare([slow, fast], ["single", "grouped"])
    assert result["budgets_s"] == [10.0, 20.0, 30.0, 40.0]          # up to the shorter run's 40 s
    assert result["ap_within_budget"]["single"] == [None, 0.60, 0.60, 0.70]
    assert result["ap_within_budget"]["grouped"] == [0.65, 0.72, 0.72, 0.80]   # not its 80 s value
    assert ap_within([(1.0, 1, 0.5)], 0.5) is None
    out = tmp_path / "curves.png"
    assert main([str(slow), str(fast), "--out", str(out)]) == 0 and out.stat().st_size > 1000


def test_bad_runs_are_one_clear_error(tmp_path):
    empty = _run(tmp_path, "noval", [(5, 10.0, None)])
    with pytest.raises(SystemExit) as exc:
        main([str(empty)])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main([str(tmp_path / "missing")])
