"""When has a run converged?  The rule of the published run, read from its ``log.csv``.

    python -m o2o_core.training.convergence RUN/log.csv --next [--min-steps 5000] [--max-steps 40000]
    python -m o2o_core.training.convergence RUN/log.csv --last-step

The rule: a run has converged once it has trained at least ``min_steps`` steps and its
validation AP has not improved by more than ``min_gain`` (0.5 AP points) over the last
``window`` (20 %) of its steps, that is, the best validation AP logged after step
``(1 - window) * last`` exceeds the best one logged up to that step by at most
``min_gain``.  Validation APs are first smoothed by a running mean over ``smooth`` (3)
consecutive evaluations, so that one lucky evaluation of a 1000-trial validation set does
not count as progress.

``--next`` prints ``converged``, ``max-steps`` (not converged, but the cap is reached) or
the step count to train to next: the last step times ``growth`` (1.25), rounded up to
the validation interval, at most ``max_steps``.  ``--last-step`` prints the last step that
logged a validation AP.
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
    min_steps: int = 5000
    max_steps: int = 40000
    window: float = 0.2
    min_gain: float = 0.005
    smooth: int = 3
    growth: float = 1.25

    def describe(self) -> str:
        """The rule in one line of prose (the module docstring's)."""
        return (f"at least {self.min_steps} steps, then stop once the validation AP, smoothed over "
                f"{self.smooth} evaluations, has gained at most {100 * self.min_gain:.1f} points over the "
                f"last {100 * self.window:.0f} % of the steps; at most {self.max_steps} steps")


def validation_points(log_csv: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(steps [k] int, val_ap [k] float) of the rows of ``log_csv`` that logged a validation AP."""
    path = Path(log_csv)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist (has the run started?)")
    rows = [r for r in read_log(path) if r.get("val_ap") not in (None, "")]
    if not rows:
        raise ValueError(f"{path} holds no validation AP (train with --val-size > 0 and --val-every)")
    steps = np.array([int(r["step"]) for r in rows])
    aps = np.array([float(r["val_ap"]) for r in rows])
    order = np.argsort(steps, kind="stable")
    return steps[order], aps[order]


def smoothed(values: np.ndarray, width: int) -> np.ndarray:
    """Trailing running mean over ``width`` values (the first ones over what exists) [k]."""
    width = max(1, int(width))
    sums = np.cumsum(np.concatenate([[0.0], values]))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - width)
    return (sums[idx] - sums[lo]) / (idx - lo)


def recent_gain(steps: np.ndarray, aps: np.ndarray, rule: ConvergenceRule) -> float:
    """Best smoothed AP after step (1 - window) * last minus the best one up to it
    (+inf when either side has no evaluation yet)."""
    ap = smoothed(aps, rule.smooth)
    cut = (1.0 - rule.window) * steps[-1]
    before, after = ap[steps <= cut], ap[steps > cut]
    if len(before) == 0 or len(after) == 0:
        return math.inf
    return float(after.max() - before.max())


def next_target(steps: np.ndarray, aps: np.ndarray, rule: ConvergenceRule, every: int | None = None):
    """``"converged"``, ``"max-steps"`` or the next step count (int) to train to."""
    last = int(steps[-1])
    if last >= rule.min_steps and recent_gain(steps, aps, rule) <= rule.min_gain:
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
    p.add_argument("--window", type=float, default=d.window, help="fraction of the steps (default 0.2)")
    p.add_argument("--min-gain", type=float, default=d.min_gain, help="AP, not points (default 0.005)")
    p.add_argument("--smooth", type=int, default=d.smooth, help="evaluations in the running mean (default 3)")
    p.add_argument("--growth", type=float, default=d.growth)
    args = p.parse_args(argv)
    try:
        steps, aps = validation_points(args.log_csv)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.last_step:
        print(int(steps[-1]))
        return 0
    rule = ConvergenceRule(args.min_steps, args.max_steps, args.window, args.min_gain, args.smooth, args.growth)
    result = next_target(steps, aps, rule)
    gain = recent_gain(steps, aps, rule)
    print(f"step {int(steps[-1])}: smoothed val AP gain over the last {rule.window:.0%} of steps "
          f"{gain * 100:+.2f} points -> {result}", file=sys.stderr)
    print(result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
