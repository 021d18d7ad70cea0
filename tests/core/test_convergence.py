"""The stopping rule: a slope test over the last validation points, its error from the
recorded bootstrap errors or the residuals; against the rule before (tools/)."""

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from o2o_core.training.convergence import (
    ConvergenceRule,
    main,
    next_target,
    slope_test,
    smoothed,
    window_of,
)

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("compare_convergence_rules",
                                               ROOT / "experiments" / "studies" / "compare_convergence_rules.py")
compare_rules = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compare_rules)

RULE = ConvergenceRule(min_steps=5000, max_steps=40000)
STEPS = np.arange(250, 8001, 250)                                   # 32 evaluations, as the records


def _log(tmp_path, steps, aps, ses=None):
    """A log.csv with a training-only row after every validation; ``ses`` None: no column."""
    path = tmp_path / "log.csv"
    head = "step,wall_s,loss,val_ap" + ("" if ses is None else ",val_ap_se")
    lines = [head]
    for i, (s, ap) in enumerate(zip(steps, aps)):
        lines.append(f"{s},{s / 10},0.5,{ap}" + ("" if ses is None else f",{ses[i]}"))
        lines.append(f"{s + 1},{s / 10},0.5," + ("" if ses is None else ","))
    path.write_text("\n".join(lines) + "\n")
    return path


def _slow_rise(seed=4):
    """Still rising, +0.6 AP points per 1000 steps, with 1 point of noise per evaluation."""
    rng = np.random.default_rng(seed)
    return 0.80 + 0.006 * STEPS / 1000 + 0.01 * rng.normal(size=len(STEPS))


def test_a_run_still_rising_slowly_with_noise_stops_by_the_old_rule_but_not_by_the_slope_test():
    aps = _slow_rise()
    assert compare_rules.old_next_target(STEPS, aps, RULE) == "converged"        # max of many vs max of few
    assert compare_rules.old_gain(STEPS, aps) <= 0.005
    ses = np.full(len(STEPS), 0.01)                                  # the recorded errors: 1 point
    for errors in (None, ses):                                       # from the residuals, or recorded
        test = slope_test(STEPS, aps, RULE, errors)
        assert test.slope > 0.25 and test.upper > RULE.max_slope, test
        assert next_target(STEPS, aps, RULE, ses=errors) == 10000    # 8000 x 1.25
    assert slope_test(STEPS, aps, RULE, ses).source == "recorded"
    assert slope_test(STEPS, aps, RULE).source == "residuals"


def test_a_flat_noisy_run_stops_by_both_rules():
    rng = np.random.default_rng(2)
    aps = np.minimum(0.85, 0.6 + 0.1 * STEPS / 1000) + 0.003 * rng.normal(size=len(STEPS))
    ses = np.full(len(STEPS), 0.003)
    assert compare_rules.old_next_target(STEPS, aps, RULE) == "converged"
    for errors in (None, ses):
        assert slope_test(STEPS, aps, RULE, errors).upper < RULE.max_slope
        assert next_target(STEPS, aps, RULE, ses=errors) == "converged"


def test_the_recorded_errors_set_the_bound_and_excess_scatter_widens_it():
    rng = np.random.default_rng(2)
    aps = 0.85 + 0.003 * rng.normal(size=len(STEPS))
    tight = slope_test(STEPS, aps, RULE, np.full(len(STEPS), 0.003))
    wide = slope_test(STEPS, aps, RULE, np.full(len(STEPS), 0.02))   # a validation 7x noisier
    assert wide.slope == pytest.approx(tight.slope) and wide.se > 5 * tight.se
    assert next_target(STEPS, aps, RULE, ses=np.full(len(STEPS), 0.02)) == 10000
    # errors far below the scatter: the residuals' reduced chi-square scales the error up
    tiny = slope_test(STEPS, aps, RULE, np.full(len(STEPS), 1e-5))
    assert tiny.se == pytest.approx(slope_test(STEPS, aps, RULE).se, rel=1e-9)
    # one point without a recorded error: the whole window falls back to the residuals
    partial = np.full(len(STEPS), 0.003)
    partial[-1] = math.nan
    assert slope_test(STEPS, aps, RULE, partial).source == "residuals"


def test_the_slope_and_its_error_are_least_squares_closed_forms():
    steps = np.array([1000, 2000, 3000, 4000])
    aps = np.array([0.50, 0.52, 0.51, 0.55])                        # points 50, 52, 51, 55
    rule = ConvergenceRule(min_steps=0, window=1.0, min_points=1)
    test = slope_test(steps, aps, rule)
    # x = 1..4 (thousands), xbar 2.5, sxx 5; slope = sum (x - xbar) y / sxx = 7 / 5
    assert test.slope == pytest.approx(1.4)
    residuals = np.array([50, 52, 51, 55]) - (48.5 + 1.4 * np.arange(1, 5))   # intercept 52 - 1.4 * 2.5
    se = math.sqrt(np.sum(residuals ** 2) / 2 / 5)                   # t(0.95, 2 dof) = 2.919986
    assert test.se == pytest.approx(se) and test.upper == pytest.approx(1.4 + 2.919986 * se, rel=1e-6)
    # weights 1/se^2: the points are weighted, the fitted line passes the exact ones
    weighted = slope_test(steps, np.array([0.50, 0.51, 0.52, 0.53]), rule, np.array([0.01, 0.01, 0.02, 0.02]))
    assert weighted.slope == pytest.approx(1.0) and weighted.source == "recorded"
    w = 1 / np.array([1.0, 1.0, 2.0, 2.0]) ** 2
    x = np.arange(1, 5)
    xm = np.sum(w * x) / np.sum(w)
    assert weighted.se == pytest.approx(1 / math.sqrt(np.sum(w * (x - xm) ** 2)))
    assert weighted.upper == pytest.approx(1.0 + 1.644854 * weighted.se, rel=1e-6)


def test_the_window_is_the_second_half_but_at_least_min_points():
    assert window_of(STEPS, RULE).sum() == 16 and STEPS[window_of(STEPS, RULE)][0] == 4250
    short = np.arange(250, 2001, 250)                               # 8 points, 4 in the second half
    assert window_of(short, RULE).sum() == 8
    assert slope_test(np.array([250, 500]), np.array([0.5, 0.6]), RULE).upper == math.inf


def test_min_steps_and_max_steps_bound_the_run():
    flat = np.full(4, 0.9)
    assert next_target(np.array([250, 500, 750, 900]), flat, RULE) == 5000      # below min_steps
    rising = np.linspace(0.5, 0.9, 160)
    assert next_target(np.arange(250, 40001, 250), rising, RULE) == "max-steps"
    assert next_target(np.arange(250, 35001, 250), rising[:140], RULE) == 40000  # capped


def test_smoothed_is_a_trailing_mean():
    assert smoothed(np.array([1.0, 2.0, 3.0, 4.0]), 2) == pytest.approx([1.0, 1.5, 2.5, 3.5])


def test_cli_reads_the_recorded_errors_and_prints_next_and_last_step(tmp_path, capsys):
    aps = _slow_rise()
    path = _log(tmp_path, STEPS, aps)
    assert main([str(path), "--next"]) == 0
    out = capsys.readouterr()
    assert out.out.strip() == "10000" and "error from residuals" in out.err
    rng = np.random.default_rng(2)
    flat = 0.85 + 0.003 * rng.normal(size=len(STEPS))
    path = _log(tmp_path, STEPS, flat, ses=np.full(len(STEPS), 0.003))
    assert main([str(path), "--next"]) == 0
    out = capsys.readouterr()
    assert out.out.strip() == "converged" and "error from recorded" in out.err
    path = _log(tmp_path, STEPS, flat, ses=np.full(len(STEPS), 0.05))      # the same curve, far noisier
    assert main([str(path), "--next"]) == 0
    assert capsys.readouterr().out.strip() == "10000"
    assert main([str(path), "--last-step"]) == 0
    assert capsys.readouterr().out.strip() == "8000"


def test_cli_reports_a_missing_log_clearly(tmp_path, capsys):
    assert main([str(tmp_path / "log.csv"), "--next"]) == 2
    assert "does not exist" in capsys.readouterr().err


FAKE_O2O = """#!{python}
import sys, pathlib
import numpy as np
args = sys.argv[1:]
out, steps = pathlib.Path(args[args.index("--out") + 1]), int(args[args.index("--steps") + 1])
out.mkdir(parents=True, exist_ok=True)
log = out / "log.csv"
done = 0 if not log.exists() else max(int(l.split(",")[0]) for l in log.read_text().splitlines()[1:])
with open(log, "a") as f:
    if not done:
        f.write("step,val_ap,val_ap_se\\n")
    for step in range(done + 250, steps + 1, 250):       # rises +0.6 points / 1000 steps until 9000, then flat
        noise = 0.01 * np.random.default_rng([0, step]).normal()
        f.write(f"{{step}},{{0.80 + 0.006 * min(step, 9000) / 1000 + noise}},0.01\\n")
"""


def test_the_pipeline_trains_ours_on_while_the_slope_test_says_it_still_rises(tmp_path):
    """experiments/pipeline.sh train-ours, with a stand-in `o2o` that logs a curve rising
    +0.6 points per 1000 steps (1 point of noise) until step 9000: the rule before stopped
    such a run at 5000; the slope test trains it on until the rise is gone."""
    fake = tmp_path / "o2o"
    fake.write_text(FAKE_O2O.format(python=sys.executable))
    fake.chmod(0o755)
    env = {**os.environ, "O2O": str(fake), "PY": sys.executable, "RUNS": str(tmp_path / "runs"),
           "DATA": str(tmp_path / "data")}
    done = subprocess.run(["bash", str(ROOT / "experiments" / "pipeline.sh"), "train-ours", "placement"],
                          capture_output=True, text=True, env=env, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    targets = [int(line.rsplit(" ", 1)[1]) for line in done.stdout.splitlines() if "train placement/ours" in line]
    assert targets[:3] == [5000, 6250, 8000]                         # x1.25, up to the 250 grid
    assert len(targets) > 3 and targets[-1] <= 40000
    steps, aps, _ = compare_rules.validation_series(tmp_path / "runs" / "placement-ours" / "log.csv")
    first = np.flatnonzero(steps == 5000)[0] + 1
    assert compare_rules.old_next_target(steps[:first], aps[:first], RULE) == "converged"
