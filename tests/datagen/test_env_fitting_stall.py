"""Fitting's fast-path exits while closing and in the drop test give the labels of the paths
without them: a drawer blocked by a tall bottle is found blocked by the short sliding
stall window long before the 2000-step windows (and the reference path, 20000 steps,
agrees); freely closing parts, from every open degree, never look stalled; skipping the
drop test's steps after everything sleeps changes no pose."""

import pytest
from helpers.fitting_cases import drawer_open_scene, on_drawer

from sim_datagen.envs import make_env

NO_SHORT = {"close_stall_short_steps": 10**6}     # only the 2000-step aligned windows


def _close(env, scene):
    """(ok, steps) of closing the scene's parts with nothing on them, from its snapshot."""
    scene.restore()
    art = scene.extras["articulation"]
    try:
        return env._drive_closed(scene.scene, art, scene.extras["closed"], scene.extras["close_to"],
                                 scene.extras["may_sleep"])
    finally:
        scene.restore()


def test_a_blocked_drawer_is_found_by_the_short_window_with_the_reference_label(lib):
    fast, old = make_env("fitting", lib), make_env("fitting", lib, NO_SHORT)
    ref = make_env("fitting", lib, {"reference_mode": True, "use_sleep": False})
    scene = drawer_open_scene(fast, lib, 1.0)
    trial = fast.make_trial(scene, on_drawer(scene, lib, -0.15)[0], lib.get("bottle", 0), 0.0, 1.0)
    outs = {name: env.run_trial(scene, trial) for name, env in (("fast", fast), ("old", old), ("ref", ref))}
    assert outs["fast"].reason == outs["old"].reason == outs["ref"].reason == "blocked"
    assert outs["fast"].label is outs["old"].label is outs["ref"].label is False
    assert outs["fast"].meta["close_steps"] < 2000 <= outs["old"].meta["close_steps"]
    assert outs["ref"].meta["close_steps"] == ref.config["close_max_steps"]
    # still blocked at the same place: the rest of the steps did not move it
    assert outs["fast"].meta["final_qpos"] == pytest.approx(outs["ref"].meta["final_qpos"], abs=1e-3)


@pytest.mark.parametrize("fraction", [0.02, 0.1, 0.5, 1.0])
def test_freely_closing_parts_never_look_stalled(lib, fraction):
    """From every open degree (at 0.02 the part starts next to its limit and closes slowest)
    the drawer closes, in the very same step with the short window as without it; so does
    the drawer with a short can on it."""
    fast, old = make_env("fitting", lib), make_env("fitting", lib, NO_SHORT)
    scene = drawer_open_scene(fast, lib, fraction)
    assert _close(fast, scene) == _close(old, scene)
    assert _close(fast, scene)[0] is True
    if fraction >= 0.5:
        trial = fast.make_trial(scene, on_drawer(scene, lib, -0.15)[0], lib.get("can", 0), 0.0, 1.0)
        a, b = fast.run_trial(scene, trial), old.run_trial(scene, trial)
        assert a.label is b.label is True and a.meta["close_steps"] == b.meta["close_steps"]


def test_a_stall_within_creeping_reach_of_closed_is_left_to_the_aligned_windows(lib):
    """The short window stops only a part too far from closed to creep there at the stall's
    rate in the steps left.  With ``stall_move`` 1 (any motion "stalls") that reach is
    (20000 - 5000 - 300) / 300 m, beyond the blocked drawer's distance: the short window
    must hold back and the first aligned window (step 2000) decides."""
    env = make_env("fitting", lib, {"stall_move": 1.0})
    scene = drawer_open_scene(env, lib, 1.0)
    trial = env.make_trial(scene, on_drawer(scene, lib, -0.15)[0], lib.get("bottle", 0), 0.0, 1.0)
    out = env.run_trial(scene, trial)
    assert out.reason == "blocked" and out.meta["close_steps"] == 2000, out.meta


def test_skipping_the_steps_of_a_sleeping_drop_changes_no_pose(lib):
    skip, step = make_env("fitting", lib), make_env("fitting", lib, {"skip_asleep_steps": False})
    scene = drawer_open_scene(skip, lib, 1.0)
    top = lib.get("cabinet", 0).size[2]
    for point, acting in ((on_drawer(scene, lib, -0.15)[0], "bottle"), (on_drawer(scene, lib, -0.15)[0], "can"),
                          ([-0.1, 0.0, top], "can")):
        trial = skip.make_trial(scene, point, lib.get(acting, 0), 0.0, 1.0)
        a, b = skip.run_trial(scene, trial), step.run_trial(scene, trial)
        assert "asleep_in_phase1_at" in a.meta, a.meta        # the skip was exercised
        assert (a.label, a.reason) == (b.label, b.reason)
        assert a.meta["final_pose"] == b.meta["final_pose"]     # bit-identical
        assert a.meta["steps"] == b.meta["steps"] and a.meta.get("close_steps") == b.meta.get("close_steps")


def test_both_drop_tasks_skip_sleeping_drop_steps_by_default_and_the_option_turns_it_off(lib):
    for task in ("fitting", "placement"):
        assert make_env(task, lib).config["skip_asleep_steps"] is True
        assert make_env(task, lib, {"skip_asleep_steps": False}).config["skip_asleep_steps"] is False