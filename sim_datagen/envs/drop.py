"""The drop test shared by placement and fitting (paper sec. 4.1, reference thresholds).

The acting object starts 1 cm above the interaction point p (r_T(O)) and is released.
It succeeds when all of these hold (the paper's three criteria, the reference's numbers):

1. start collision: after one step, no contact of the acting object (impulse or
   penetration, :func:`~.checks.contact_partners`);
2. phase 1 (2000 steps): rotation <= 5 deg, horizontal drift <= 5 mm, not below the
   scene (``min_z``); every step is checked and phase 1 always runs to its end;
3. phase 2 (10000 steps): from the pose at the end of phase 1, rotation <= 2 deg and
   motion <= 1e-4 m on every axis;
4. "finally stays on the countertop": at the end the object rests in contact with the
   scene body it was dropped on (``target``: the body or link under p), not only with a
   clutter item it slid onto or with the catch plane (:func:`~.checks.resting_partners`).

Fast-path shortcuts (all off in ``reference_mode`` and with ``use_sleep`` off), each exact
under the simulated physics: once every body sleeps (checked every 10 steps), phase 1
ends without pose checks (a sleeping scene with nothing acting on it cannot move; with
``skip_asleep_steps``, on by default, those steps are not run at all, which leaves every
pose and label as it was; off, they are stepped), and phase 2 stops as a success.  Checks are never sampled: drift and
rotation can exceed a threshold and come back, so every awake step is checked.

Sleeping.  PhysX puts a body to sleep when its kinetic energy stays below a threshold
for 200 steps; the default (0.005 m^2/s^2, about 0.1 m/s) freezes slow creep and tipping,
and any threshold low enough to keep slow creep awake (< ~1e-7) never lets some resting
objects sleep at all (the solver's jitter of a cylinder on a table stays above it).  So
in the fast path (``use_sleep`` on, ``reference_mode`` off) the acting object's PhysX
threshold is 0 and it is put to sleep by its pose instead (also with ``use_sleep`` off,
which only turns the exits off): once it moved less than
``rest_sleep_move`` (2e-6 m, every axis) and turned less than ``rest_sleep_rot_deg``
(0.02 deg) over ``rest_sleep_steps`` (200) steps, checked every 10 steps.  A steady
motion that phase 2 could detect (1e-4 m or 2 deg in 10000 steps) moves it more than that
in 200 steps, so it stays awake.  Phase 2 stops early, as a success, once every body of
the scene sleeps: a sleeping scene cannot move again without an outside push.  In
``reference_mode`` nothing may sleep (threshold 0 on every dynamic body and link, as the
reference code's scene), and every step of both phases runs.
"""

from __future__ import annotations

from contextlib import contextmanager

from sim_datagen.physics.sleeping import sleeping_disabled

from .checks import PoseWatch, all_asleep, contact_partners, resting_partners, rigid_component

DROP_DEFAULTS = {
    "phase1_steps": 2000,
    "phase1_max_rot_deg": 5.0,
    "phase1_max_xy": 5e-3,
    "phase2_steps": 10000,
    "phase2_max_rot_deg": 2.0,
    "phase2_max_move": 1e-4,
    # fast path only: the acting object's PhysX sleep threshold (mass-normalised kinetic
    # energy, m^2/s^2): 0, PhysX never puts it to sleep by its velocity ...
    "acting_sleep_threshold": 0.0,
    # ... it is put to sleep once its pose stayed within these for this many steps (see the
    # module docstring: any steady motion that phase 2 could detect moves it further)
    "rest_sleep_steps": 200,
    "rest_sleep_move": 2e-6,
    "rest_sleep_rot_deg": 0.02,
    # fast path only: phase 1's steps after every body sleeps are not run (exact: a step of a
    # scene that sleeps through changes no state)
    "skip_asleep_steps": True,
}


def shortcuts_on(config: dict) -> bool:
    """True when the fast path's exact-by-sleeping shortcuts may be used."""
    return bool(config["use_sleep"]) and not bool(config.get("reference_mode", False))


@contextmanager
def trial_sleeping(scene, entity, config: dict):
    """Context around a whole trial (after the acting object was added): reference mode
    disables sleeping everywhere (thresholds restored on exit); the fast path lowers only
    the acting object's sleep threshold (see the module docstring)."""
    if config.get("reference_mode", False):
        with sleeping_disabled(scene):
            yield
    else:
        rigid_component(entity).set_sleep_threshold(float(config["acting_sleep_threshold"]))
        yield


def drop_test(scene, entity, config: dict, min_z: float, target: str | None) -> tuple[bool, str, dict]:
    """Run the checks on ``entity`` (already placed at its start pose, inside
    :func:`trial_sleeping`).

    Args:
        scene: the sapien.Scene.
        entity: the acting object's entity.
        config: the env config (keys of :data:`DROP_DEFAULTS`, ``use_sleep``,
            ``reference_mode``).
        min_z: world height below which the object counts as fallen.
        target: entity name of the scene body (or link) under p; None when nothing was
            found under p, then any resting contact except the catch plane counts.

    Returns:
        (ok, reason, info) with reason ``start_collision`` / ``phase1_<why>`` /
        ``phase2_<why>`` / ``off_surface`` / ``stable`` and info
        {'steps': int, 'contacts': [...], 'resting_on': [...], 'asleep_at': int}.
    """
    fast = shortcuts_on(config)
    step = scene.physx_system.step          # the Scene.step wrapper adds a Python call per step
    step()
    steps = 1
    partners = contact_partners(scene, entity)
    if partners:
        return False, "start_collision", {"steps": steps, "contacts": sorted(partners)}

    info: dict = {}
    phases = (("phase1", int(config["phase1_steps"]), config["phase1_max_rot_deg"],
               {"max_xy": config["phase1_max_xy"]}),
              ("phase2", int(config["phase2_steps"]), config["phase2_max_rot_deg"],
               {"max_xyz": config["phase2_max_move"]}))
    # pose-based sleeping is part of the fast path's physics (with or without its exits)
    rest = None if config.get("reference_mode", False) else RestSleep(entity, config)
    for name, count, max_rot, limits in phases:
        watch = PoseWatch(entity)
        for i in range(1, count + 1):
            step()
            steps += 1
            why = watch.exceeded(max_rot, min_z=min_z, **limits)
            if why:
                return False, f"{name}_{why}", {"steps": steps}
            if rest is not None and i % 10 == 0 and rest.update(steps) and fast and all_asleep(scene):
                if name == "phase2":
                    # nothing moves any more: the remaining steps would see no motion
                    info["asleep_at"] = steps
                    break
                # phase 1 runs to its end, but with every body asleep and nothing acting on
                # the scene no pose can change: the remaining steps need no checks; with
                # ``skip_asleep_steps`` they are not even stepped: a step of a scene that
                # sleeps through changes no state (tests/datagen/test_env_fitting_stall.py)
                if not config["skip_asleep_steps"]:
                    for _ in range(count - i):
                        step()
                info["asleep_in_phase1_at"] = steps
                steps += count - i
                break
    resting = resting_partners(scene, entity)
    steps += 1
    info.update(steps=steps, resting_on=sorted(resting))
    if not on_target(resting, target):
        return False, "off_surface", info
    return True, "stable", info


class RestSleep:
    """Puts the acting object to sleep once its pose has stayed put (see the module docstring).

    ``update(step)`` runs every few steps; it returns True when the body sleeps (already,
    or put to sleep now).
    """

    def __init__(self, entity, config: dict):
        self.entity = entity
        self.body = rigid_component(entity)
        self.window = int(config["rest_sleep_steps"])
        self.move = float(config["rest_sleep_move"])
        self.rot = float(config["rest_sleep_rot_deg"])
        self.anchor = PoseWatch(entity)
        self.since = 0

    def update(self, step: int) -> bool:
        if self.body.is_sleeping:
            return True
        if self.anchor.exceeded(self.rot, max_xyz=self.move):
            self.anchor, self.since = PoseWatch(self.entity), step
            return False
        if step - self.since >= self.window:
            self.body.put_to_sleep()
            return True
        return False


#: Entity name of placement's catch plane (never a surface an object may rest on).
CATCH_PLANE = "catch_plane"


def on_target(resting: set[str], target: str | None) -> bool:
    """Criterion 4: resting on ``target`` (or, with no target, on anything but the catch plane)."""
    if target is None:
        return bool(resting - {CATCH_PLANE})
    return target in resting
