"""The drop test shared by placement and fitting (paper sec. 4.1, reference thresholds).

The acting object starts 1 cm above the interaction point (r_T(O)) and is released:

1. start collision: after one step, any contact of the acting object (impulse or
   penetration, :func:`~.checks.contact_partners`) fails the trial;
2. phase 1 (2000 steps): rotation > 5 deg, horizontal drift > 5 mm, or falling below
   the scene fails it;
3. phase 2 (10000 steps): from the pose at the end of phase 1, rotation > 2 deg or any
   motion > 1e-4 m fails it.

Each phase stops as soon as the trial has failed.  Both phases also stop early, as a
success, once every body in the scene sleeps (checked every 10 steps): a sleeping
scene cannot move again without an outside push, so the remaining steps would change
nothing.  ``use_sleep=False`` runs every step, as the reference code (which disabled
sleeping) did.
"""

from __future__ import annotations

from .checks import PoseWatch, all_asleep, contact_partners

DROP_DEFAULTS = {
    "phase1_steps": 2000,
    "phase1_max_rot_deg": 5.0,
    "phase1_max_xy": 5e-3,
    "phase2_steps": 10000,
    "phase2_max_rot_deg": 2.0,
    "phase2_max_move": 1e-4,
}


def drop_test(scene, entity, config: dict, min_z: float, use_sleep: bool = True) -> tuple[bool, str, dict]:
    """Run the three checks on ``entity`` (already placed at its start pose).

    Args:
        scene: the sapien.Scene.
        entity: the acting object's entity.
        config: thresholds with the keys of :data:`DROP_DEFAULTS`.
        min_z: world height below which the object counts as fallen.
        use_sleep: allow the all-asleep shortcut in phase 2.

    Returns:
        (ok, reason, info) with reason ``start_collision`` / ``phase1_<why>`` /
        ``phase2_<why>`` / ``stable`` and info {'steps': int, 'contacts': [...]}.
    """
    scene.step()
    steps = 1
    partners = contact_partners(scene, entity)
    if partners:
        return False, "start_collision", {"steps": steps, "contacts": sorted(partners)}

    phases = (("phase1", config["phase1_steps"], config["phase1_max_rot_deg"],
               {"max_xy": config["phase1_max_xy"]}),
              ("phase2", config["phase2_steps"], config["phase2_max_rot_deg"],
               {"max_xyz": config["phase2_max_move"]}))
    for name, count, max_rot, limits in phases:
        watch = PoseWatch(entity)
        for i in range(int(count)):
            scene.step()
            steps += 1
            why = watch.exceeded(max_rot, min_z=min_z, **limits)
            if why:
                return False, f"{name}_{why}", {"steps": steps}
            if use_sleep and i % 10 == 9 and all_asleep(scene):
                # nothing moves any more: the remaining steps would see no motion
                return True, "stable", {"steps": steps, "asleep_at": steps}
    return True, "stable", {"steps": steps}
