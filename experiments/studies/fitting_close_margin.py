"""How far from a stall are freely closing parts?  Evidence for fitting's short stall window.

    .venv/bin/python -m experiments.studies.fitting_close_margin --scenes 20 --seed 21 \
        --env-config '{"close_stall_short_steps": 1000000}'

Builds and scans fitting scenes the generator's way (open3d camera, 10000 points), runs
their trials with the default env (plus ``--env-config``; the one above turns the short
stall window off, so blocked trials run to the 2000-step windows) and records every joint position of every closing
(``FittingEnv._drive_closed``, after the drop test).  For each window length L it prints,
over the trials whose parts closed (``closed`` / ``outside``), the smallest motion of the
joints (max over joints) across any L-step window ending on a multiple of 100 steps before
the parts closed, and whether the short stall rule (motion < ``stall_move``) would have
fired on any of them; and, for the blocked trials, at which step it fires.  Motion is in
metres (drawers) or radians (doors).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

WINDOWS = (100, 200, 300, 500, 1000)


class _Recorder:
    """Stands in for a sapien.Scene inside ``_drive_closed``: steps it, records qpos [dof]."""

    def __init__(self, sim, art, rows: list):
        self._sim, self._art, self._rows = sim, art, rows
        recorder = self

        class _System:
            def __getattr__(self, name):
                return getattr(sim.physx_system, name)

            def step(self):
                sim.physx_system.step()
                recorder._rows.append(np.array(recorder._art.qpos, dtype=np.float64))

        self.physx_system = _System()

    def __getattr__(self, name):
        return getattr(self._sim, name)


def _windows(q: np.ndarray, closed: np.ndarray, tolerance: float, length: int) -> list[tuple[int, float]]:
    """(end step, joint motion over the window) of every ``length``-step window ending on a
    multiple of 100 while the parts are still open."""
    out = []
    start = np.vstack([q[:1], q])         # row k: qpos after k steps (row 0 stands for the start)
    for k in range(100, len(q) + 1, 100):
        if np.abs(start[k] - closed).max() < tolerance:
            break
        if k >= length:
            out.append((k, float(np.abs(start[k] - start[k - length]).max())))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", default="train_cat_train_shape")
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--trials-per-scene", type=int, default=10)
    ap.add_argument("--seed", type=int, default=21)
    ap.add_argument("--env-config", default="{}", help="JSON dict of fitting env options")
    args = ap.parse_args(argv)
    import json

    env_config = json.loads(args.env_config)

    from experiments.studies.profile_trials import _work
    from o2o_core.platform.cpu_features import cpu_features
    from sim_datagen.assets import AssetLibrary
    from sim_datagen.envs import make_env

    env = make_env("fitting", AssetLibrary(), env_config)
    drive_closed = env._drive_closed
    traces: list = []

    def recorded(sim, art, closed, close_to, may_sleep):
        rows: list = []
        result = drive_closed(_Recorder(sim, art, rows), art, closed, close_to, may_sleep)
        traces.append((np.array(rows), np.asarray(closed, dtype=np.float64)))
        return result

    env._drive_closed = recorded
    closing, blocked = [], []
    for scene, trials in _work(env, args):          # built and scanned as profile_trials does
        for trial in trials:
            traces.clear()
            out = env.run_trial(scene, trial)
            if out.reason in ("closed", "outside", "blocked") and traces:
                (closing if out.reason != "blocked" else blocked).append(traces[-1])
    tol, stall = float(env.config["close_tolerance"]), float(env.config["stall_move"])
    print(f"fitting close margin: {args.scenes} scenes, seed {args.seed}, {len(closing)} closing and "
          f"{len(blocked)} blocked trials; CPU {cpu_features().model}")
    for length in WINDOWS:
        moves = [m for q, c in closing for _, m in _windows(q, c, tol, length)]
        fires = sum(any(m < stall for _, m in _windows(q, c, tol, length)) for q, c in closing)
        at = [next((k for k, m in _windows(q, c, tol, length) if m < stall), None) for q, c in blocked]
        found = [k for k in at if k is not None]
        print(f"L={length}: closing trials: smallest window motion "
              f"{min(moves) if moves else float('nan'):.2e} ({len(moves)} windows), rule fires in {fires}; "
              f"blocked: fires in {len(found)} of {len(blocked)}, median step "
              f"{int(np.median(found)) if found else '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
