"""Profile the trials of one task and time its shortcuts against the every-step path.

    .venv/bin/python -m experiments.studies.profile_trials --task pushing --scenes 4 --trials-per-scene 10 --seed 3

Builds and scans ``--scenes`` scenes the generator's way (open3d camera, 10000 points),
samples the trials once, then

1. runs every trial once under cProfile and prints the top entries by own time
   (``--top``), with milliseconds per trial and PhysX steps per trial;
2. times the same trials ``--repeats`` times with the default env (every shortcut on) and
   with the task's every-step variant (or ``--baseline-config``: e.g. the path before a
   shortcut), interleaved trial by trial (the first of the two alternating), and prints
   the medians, their ratio and whether the labels are identical.

Every-step variants: pushing ``{"reach_margin": 1e9}`` (the pusher is never out of reach,
so the early exit never fires), stacking ``{"use_sleep": False}`` (no all-asleep exit),
placement and fitting ``{"use_sleep": False}`` (no all-asleep exit or unchecked steps in
the drop test, no stall or all-asleep exit while closing; the physics is the same).
The CPU model and the load average are printed with the figures: on a shared machine,
compare ratios from one run, not absolute times across runs.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import time

import numpy as np

EVERY_STEP = {"pushing": {"reach_margin": 1e9}, "stacking": {"use_sleep": False},
              "placement": {"use_sleep": False}, "fitting": {"use_sleep": False}}


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", required=True, choices=sorted(EVERY_STEP))
    ap.add_argument("--split", default="train_cat_train_shape")
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--trials-per-scene", type=int, default=10)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--baseline-config", default=None, metavar="JSON",
                    help="env options of the variant to time against (default: the task's every-step "
                         "variant), e.g. '{\"upright_exit\": false}' for the path before a shortcut")
    ap.add_argument("--no-profile", action="store_true", help="skip the cProfile run")
    args = ap.parse_args(argv)
    if args.baseline_config is not None:
        import json

        try:
            args.baseline_config = json.loads(args.baseline_config)
        except json.JSONDecodeError as exc:
            ap.error(f"--baseline-config is not JSON: {exc}")
        if not isinstance(args.baseline_config, dict):
            ap.error("--baseline-config must be a JSON object")
    for name in ("scenes", "trials_per_scene", "repeats", "top"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    return args


def _work(env, args):
    from sim_datagen.camera import Camera

    cam = Camera(fps_pool=2)
    rng = np.random.default_rng(args.seed)
    work, attempts = [], 0
    while len(work) < args.scenes:
        attempts += 1
        if attempts > 20 * args.scenes:
            raise SystemExit(f"error: {attempts - 1} scene attempts gave only {len(work)} scenes")
        scene = env.build_scene(rng, args.split)
        if not scene:
            continue
        scan = cam.scan(scene.meshes(), cam.sample_pose(rng, scene.center), n_points=10000, rng=rng)
        app, pos = env.masks(scene, scan)
        trials = env.sample_trials(scene, scan, app, pos, rng, args.trials_per_scene, args.split)
        work.append((scene, trials))
    return work


def _run(env, work):
    labels, steps = [], 0
    for scene, trials in work:
        for trial in trials:
            out = env.run_trial(scene, trial)
            labels.append(out.label)
            steps += int(out.timings.get("steps", 0))
    return labels, steps


def main(argv=None) -> int:
    args = _parse(argv)
    from o2o_core.platform.cpu_features import cpu_features
    from sim_datagen.assets import AssetLibrary
    from sim_datagen.envs import make_env

    lib = AssetLibrary()
    fast = make_env(args.task, lib)
    baseline = EVERY_STEP[args.task] if args.baseline_config is None else args.baseline_config
    full = make_env(args.task, lib, baseline)
    work = _work(fast, args)
    n = sum(len(t) for _, t in work)
    print(f"{args.task}: {n} trials on {len(work)} scenes; CPU {cpu_features().model}; "
          f"load average {os.getloadavg()[0]:.1f}")

    if not args.no_profile:
        _profile(fast, work, n, args.top)

    times = {"shortcuts": [], "baseline": []}
    same, changed = True, 0
    envs = {"shortcuts": fast, "baseline": full}
    for rep in range(args.repeats):
        spent = {"shortcuts": 0.0, "baseline": 0.0}
        labels = {"shortcuts": [], "baseline": []}
        k = 0
        for scene, trials in work:
            for trial in trials:
                # trial by trial, the two variants in turn, the first one alternating: a
                # change of the machine's load hits both alike
                order = ("shortcuts", "baseline") if (k + rep) % 2 == 0 else ("baseline", "shortcuts")
                k += 1
                for name in order:
                    t0 = time.perf_counter()
                    labels[name].append(envs[name].run_trial(scene, trial).label)
                    spent[name] += time.perf_counter() - t0
        for name in times:
            times[name].append(spent[name] / n)
        changed = max(changed, sum(a != b for a, b in zip(labels["shortcuts"], labels["baseline"])))
        same = same and labels["shortcuts"] == labels["baseline"]
    med = {k: float(np.median(v)) for k, v in times.items()}
    print(f"median of {args.repeats}: shortcuts {med['shortcuts'] * 1000:.1f} ms/trial, baseline "
          f"{baseline} {med['baseline'] * 1000:.1f} ms/trial, ratio "
          f"{med['baseline'] / med['shortcuts']:.2f}; labels identical: {same} ({changed} of {n} differ); "
          f"load average {os.getloadavg()[0]:.1f}")
    return 0


def _profile(env, work, n: int, top: int) -> None:
    """Run every trial once under cProfile; print ms/trial, steps/trial and the top entries."""
    profile = cProfile.Profile()
    t0 = time.perf_counter()
    profile.enable()
    _, steps = _run(env, work)
    profile.disable()
    wall = time.perf_counter() - t0
    print(f"cProfile run: {wall / n * 1000:.1f} ms/trial, {steps / n:.0f} steps/trial "
          f"({wall / max(steps, 1) * 1e6:.0f} us/step incl. Python)")
    text = io.StringIO()
    pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(top)
    print("\n".join(line for line in text.getvalue().splitlines() if line.strip())[-4000:])


if __name__ == "__main__":
    sys.exit(main())
