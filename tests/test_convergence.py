"""The convergence rule of the published run: min steps, 0.5-point gain over the last 20 %."""

import numpy as np
import pytest

from o2o_core.training.convergence import ConvergenceRule, main, next_target, recent_gain, smoothed


def _log(tmp_path, steps, aps):
    path = tmp_path / "log.csv"
    lines = ["step,wall_s,loss,val_ap"]
    for s, ap in zip(steps, aps):
        lines.append(f"{s},{s / 10},0.5,{ap}")
        lines.append(f"{s + 1},{s / 10},0.5,")           # a training-only row: ignored
    path.write_text("\n".join(lines) + "\n")
    return path


RULE = ConvergenceRule(min_steps=1000, max_steps=4000, window=0.2, min_gain=0.005, smooth=1)


def test_smoothed_is_a_trailing_mean():
    assert smoothed(np.array([1.0, 2.0, 3.0, 4.0]), 2) == pytest.approx([1.0, 1.5, 2.5, 3.5])


def test_a_flat_curve_past_min_steps_has_converged():
    steps = np.arange(250, 2001, 250)
    aps = np.array([0.5, 0.7, 0.8, 0.85, 0.86, 0.862, 0.863, 0.864])
    # best after step 1600: 0.864 vs best up to it: 0.862 -> +0.2 points
    assert recent_gain(steps, aps, RULE) == pytest.approx(0.002)
    assert next_target(steps, aps, RULE) == "converged"


def test_a_gain_just_above_half_a_point_trains_on():
    steps = np.arange(250, 2001, 250)
    aps = np.array([0.5, 0.7, 0.8, 0.85, 0.86, 0.862, 0.863, 0.8671])   # +0.51 points
    assert next_target(steps, aps, RULE) == 2500                 # 2000 * 1.25, on the 250 grid


def test_min_steps_and_max_steps_bound_the_run():
    flat = np.full(4, 0.9)
    assert next_target(np.array([250, 500, 750, 900]), flat, RULE) == 1000   # below min_steps
    rising = np.linspace(0.5, 0.9, 16)
    assert next_target(np.arange(250, 4001, 250), rising, RULE) == "max-steps"
    assert next_target(np.arange(250, 3501, 250), rising[:14], RULE) == 4000  # capped


def test_smoothing_ignores_one_lucky_evaluation():
    steps = np.arange(250, 2501, 250)
    aps = np.array([0.5, 0.7, 0.86, 0.862, 0.862, 0.862, 0.862, 0.862, 0.862, 0.875])  # a spike at the end
    assert next_target(steps, aps, RULE) == 3250                # raw: +1.3 points; 2500 * 1.25 on the grid
    smooth = ConvergenceRule(min_steps=1000, max_steps=4000, smooth=3)
    assert next_target(steps, aps, smooth) == "converged"      # mean of the last three: +0.43 points


def test_cli_prints_next_and_last_step(tmp_path, capsys):
    path = _log(tmp_path, np.arange(250, 2001, 250), [0.5, 0.7, 0.8, 0.85, 0.86, 0.862, 0.863, 0.864])
    assert main([str(path), "--next", "--min-steps", "1000", "--smooth", "1"]) == 0
    assert capsys.readouterr().out.strip() == "converged"
    assert main([str(path), "--last-step"]) == 0
    assert capsys.readouterr().out.strip() == "2000"


def test_cli_reports_a_missing_log_clearly(tmp_path, capsys):
    assert main([str(tmp_path / "log.csv"), "--next"]) == 2
    assert "does not exist" in capsys.readouterr().err
