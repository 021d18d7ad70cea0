"""When has a run converged?  A slope test on the validation AP of its ``log.csv``.

    python -m o2o_core.training.convergence RUN/log.csv --next [--min-steps 5000] [--max-steps 40000]
    python -m o2o_core.training.convergence RUN/log.csv --last-step

The rule: a run has converged once it has trained at least ``min_steps`` steps and it is
no longer improving by more than the noise of its validation allows.  Over the *window* of
its last validation points (those after step ``(1 - window) * last``, the second half of
the run by default, and at least ``min_points`` (8) of them) a least-squares line of
``val_ap`` on the step is fitted; the run has converged when the one-sided upper
``confidence`` (95 %) bound of that line's slope is below ``max_slope`` (0.25 AP points per
1000 steps).  So a run whose curve still rises, slowly but by more than its error, trains
on; a flat curve stops once enough points pin its slope down; a curve too noisy to tell
trains on until the window holds enough points (or the run reaches ``max_steps``).

The slope's standard error comes from the error of each point:

- where every point of the window has its bootstrap AP error ``val_ap_se`` in the log
  (:func:`o2o_core.evaluation.metrics.bootstrap_ap_se`, logged at every validation), a weighted fit
  with weights ``1 / val_ap_se**2``, its slope variance scaled up by the reduced chi-square
  of the residuals where that exceeds 1 (the points scatter more than their errors say,
  e.g. from training noise between checkpoints); bound: the normal quantile;
- otherwise (logs written before ``val_ap_se`` existed) an unweighted fit, the error from
  the residuals' scatter, bound: Student's t quantile with ``points - 2`` degrees of freedom.

Consecutive validations score the same trials, so their errors are positively correlated
and partly cancel in the slope: the recorded errors make the bound conservative (the rule
stops later, not earlier).  ``max_slope`` is the old rule's 0.5-point gain spread over the
x1.25 stretch after the 8 000 steps the recorded runs reached (2 000 steps).

``--next`` prints ``converged``, ``max-steps`` (not converged, but the cap is reached) or
the step count to train to next: the last step times ``growth`` (1.25), rounded up to
the validation interval, at most ``max_steps``; the slope test goes to stderr.
``--last-step`` prints the last step that logged a validation AP.

**A run with the cosine schedule has a fixed budget.**  Its learning rate reaches its floor
at the step it was planned for (``lr_horizon``, else ``steps``, in ``RUN/checkpoint.json``),
so stopping it earlier leaves the rate high, and training it on past that step trains at the
floor.  For such a run ``--next`` prints the horizon until the run has reached it, then
``converged`` where the slope test passes there and ``max-steps`` where it does not; the
test never extends the run.  The budget is chosen before the run starts (``o2o train
--steps``).  Runs with the step schedule (and every run from before the cosine existed) keep
the rule above.

The rule before (best AP smoothed over 3 evaluations in the last 20 % of the steps vs the
best before, converged at a gain of at most 0.5 points) is kept, for comparison only, in
``experiments/studies/compare_convergence_rules.py``; docs/convergence.md shows what both decide on the
recorded runs.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from o2o_core.training.logger import read_log


@dataclass(frozen=True)
class ConvergenceRule:
    """The stopping rule's parameters (module docstring); slopes in AP points per 1000 steps."""
    min_steps: int = 5000
    max_steps: int = 40000
    window: float = 0.5
    min_points: int = 8
    max_slope: float = 0.25
    confidence: float = 0.95
    growth: float = 1.25

    def describe(self) -> str:
        """The rule in one line of prose (the module docstring's)."""
        return (f"at least {self.min_steps} steps, then stop once a line fitted to the validation AP of the "
                f"last {100 * self.window:.0f} % of the steps (at least {self.min_points} evaluations) rises "
                f"by less than {self.max_slope:g} points per 1000 steps at its {100 * self.confidence:.0f} % "
                f"upper bound, each evaluation weighted by its bootstrap error; at most {self.max_steps} steps")


@dataclass(frozen=True)
class SlopeTest:
    """The fitted slope over a window of validation points, in AP points per 1000 steps.

    ``upper`` is the one-sided upper confidence bound (inf where fewer than 3 points);
    ``source`` is ``"recorded"`` (weights from val_ap_se) or ``"residuals"``.
    """
    slope: float
    se: float
    upper: float
    points: int
    first_step: int
    last_step: int
    source: str

    def describe(self) -> str:
        return (f"slope {self.slope:+.2f} +- {self.se:.2f} points/1000 steps over steps {self.first_step}-"
                f"{self.last_step} ({self.points} evaluations, error from {self.source}), "
                f"upper bound {self.upper:+.2f}")


def validation_series(log_csv: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps [k] int, val_ap [k], val_ap_se [k]) of the rows of ``log_csv`` that logged a
    validation AP, by step; ``val_ap_se`` is NaN where the log has none (older logs)."""
    path = Path(log_csv)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist (has the run started?)")
    rows = [r for r in read_log(path) if r.get("val_ap") not in (None, "")]
    if not rows:
        raise ValueError(f"{path} holds no validation AP (train with a validation split and --val-every)")
    steps = np.array([int(r["step"]) for r in rows])
    aps = np.array([float(r["val_ap"]) for r in rows])
    ses = np.array([math.nan if r.get("val_ap_se") is None else float(r["val_ap_se"]) for r in rows])
    order = np.argsort(steps, kind="stable")
    return steps[order], aps[order], ses[order]


def validation_points(log_csv: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(steps [k] int, val_ap [k] float) of :func:`validation_series`."""
    steps, aps, _ = validation_series(log_csv)
    return steps, aps


def smoothed(values: np.ndarray, width: int) -> np.ndarray:
    """Trailing running mean over ``width`` values (the first ones over what exists) [k]."""
    width = max(1, int(width))
    sums = np.cumsum(np.concatenate([[0.0], values]))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - width)
    return (sums[idx] - sums[lo]) / (idx - lo)


def window_of(steps: np.ndarray, rule: ConvergenceRule) -> np.ndarray:
    """Boolean mask [k] of the points the slope is fitted over: after step
    ``(1 - window) * last``, widened to the last ``min_points`` where fewer."""
    inside = steps > (1.0 - rule.window) * steps[-1]
    if inside.sum() < rule.min_points:
        inside = np.zeros(len(steps), dtype=bool)
        inside[-rule.min_points:] = True
    return inside


def slope_test(steps: np.ndarray, aps: np.ndarray, rule: ConvergenceRule, ses: np.ndarray | None = None) -> SlopeTest:
    """The least-squares slope of ``aps`` [k] (fractions) on ``steps`` [k] over the rule's
    window, its standard error and upper bound (module docstring); ``ses`` [k] the points'
    bootstrap errors (NaN where unknown)."""
    from scipy import stats

    mask = window_of(np.asarray(steps), rule)
    x = np.asarray(steps, dtype=np.float64)[mask] / 1000.0         # thousands of steps
    y = 100.0 * np.asarray(aps, dtype=np.float64)[mask]             # AP points
    n = len(x)
    first, last = int(x[0] * 1000), int(x[-1] * 1000)
    sigma = None if ses is None else 100.0 * np.asarray(ses, dtype=np.float64)[mask]
    recorded = sigma is not None and bool(np.all(np.isfinite(sigma) & (sigma > 0)))
    source = "recorded" if recorded else "residuals"
    if n < 3 or np.ptp(x) == 0:
        return SlopeTest(math.nan, math.inf, math.inf, n, first, last, source)
    w = 1.0 / sigma ** 2 if recorded else np.ones(n)
    xm, ym = np.sum(w * x) / np.sum(w), np.sum(w * y) / np.sum(w)
    sxx = np.sum(w * (x - xm) ** 2)
    slope = float(np.sum(w * (x - xm) * (y - ym)) / sxx)
    residual = np.sum(w * (y - ym - slope * (x - xm)) ** 2) / (n - 2)
    if recorded:
        se = math.sqrt(max(1.0, residual) / sxx)
        quantile = float(stats.norm.ppf(rule.confidence))
    else:
        se = math.sqrt(residual / sxx)
        quantile = float(stats.t.ppf(rule.confidence, n - 2))
    return SlopeTest(slope, se, slope + quantile * se, n, first, last, source)


def schedule_horizon(log_csv: str | Path) -> int | None:
    """The step a run's cosine schedule reaches its floor, from the ``checkpoint.json`` beside
    ``log_csv``; None for a step-schedule run, a run from before the cosine, or no checkpoint."""
    import json

    from o2o_core.training.config import stored_recipe

    meta_path = Path(log_csv).with_name("checkpoint.json")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):
        return None
    saved = (meta.get("extra") or {}).get("train_config") or meta.get("train_config") or {}
    if not saved or stored_recipe(saved)["lr_schedule"] != "cosine":
        return None
    return int(saved.get("lr_horizon") or saved["steps"])


def next_target(steps: np.ndarray, aps: np.ndarray, rule: ConvergenceRule, every: int | None = None,
                ses: np.ndarray | None = None, horizon: int | None = None):
    """``"converged"``, ``"max-steps"`` or the next step count (int) to train to.

    ``horizon``: the run has a fixed budget (a cosine schedule reaching its floor there,
    :func:`schedule_horizon`): the horizon until it is reached, then the slope test's
    verdict at it, ``converged`` or ``max-steps``."""
    last = int(steps[-1])
    if horizon is not None:
        if last < horizon:
            return int(horizon)
        passed = last >= rule.min_steps and slope_test(steps, aps, rule, ses).upper < rule.max_slope
        return "converged" if passed else "max-steps"
    if last >= rule.min_steps and slope_test(steps, aps, rule, ses).upper < rule.max_slope:
        return "converged"
    if last >= rule.max_steps:
        return "max-steps"
    if last < rule.min_steps:
        return rule.min_steps
    if every is None:
        every = int(np.min(np.diff(steps))) if len(steps) > 1 else 1
    target = math.ceil(last * rule.growth / every) * every
    return int(min(rule.max_steps, max(target, last + every)))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m o2o_core.training.convergence", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log_csv", help="RUN/log.csv of a training run")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--next", action="store_true", help="print converged | max-steps | the next step count")
    mode.add_argument("--last-step", action="store_true", help="print the last step with a validation AP")
    d = ConvergenceRule()
    p.add_argument("--min-steps", type=int, default=d.min_steps)
    p.add_argument("--max-steps", type=int, default=d.max_steps)
    p.add_argument("--window", type=float, default=d.window, help="fraction of the steps (default 0.5)")
    p.add_argument("--min-points", type=int, default=d.min_points, help="evaluations in the window, at least")
    p.add_argument("--max-slope", type=float, default=d.max_slope,
                   help="AP points per 1000 steps (default 0.25)")
    p.add_argument("--confidence", type=float, default=d.confidence, help="one-sided (default 0.95)")
    p.add_argument("--growth", type=float, default=d.growth)
    args = p.parse_args(argv)
    try:
        steps, aps, ses = validation_series(args.log_csv)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.last_step:
        print(int(steps[-1]))
        return 0
    rule = ConvergenceRule(args.min_steps, args.max_steps, args.window, args.min_points, args.max_slope,
                           args.confidence, args.growth)
    horizon = schedule_horizon(args.log_csv)
    result = next_target(steps, aps, rule, ses=ses, horizon=horizon)
    budget = "" if horizon is None else f" (cosine schedule: a fixed budget of {horizon} steps)"
    print(f"step {int(steps[-1])}: {slope_test(steps, aps, rule, ses).describe()} -> {result}{budget}",
          file=sys.stderr)
    print(result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
