"""PhysX sleeping: switch it off for the reference-faithful trial path.

PhysX puts a dynamic body (or a whole articulation) to sleep once its mass-normalised
kinetic energy stays below its sleep threshold for a while (SAPIEN 3.0.3's default
threshold is 0.005, i.e. about 0.1 m/s); a sleeping body keeps its pose until something
wakes it.  That freezes bodies that creep or tip slowly.  The reference code of the
paper ran with a sleep threshold of 0 on the whole scene; with threshold 0 a body never
sleeps (checked: a box resting on the ground stays awake for 5000 steps).

SAPIEN 3 has no scene-wide switch: the threshold lives on each
``PhysxRigidDynamicComponent`` and on each ``PhysxArticulation`` (its links share it).
"""

from __future__ import annotations

from contextlib import contextmanager


def disable_sleeping(scene) -> int:
    """Set the sleep threshold of every dynamic body and articulation of ``scene`` to 0
    and wake them all.  Bodies added later need :func:`never_sleep` themselves.

    Returns the number of bodies and articulations changed (kinematic bodies excluded).
    """
    system = scene.physx_system
    count = 0
    for comp in system.rigid_dynamic_components:
        if comp.kinematic:
            continue
        never_sleep(comp)
        count += 1
    arts = {id(link.articulation): link.articulation for link in system.articulation_link_components}
    for art in arts.values():
        art.set_sleep_threshold(0.0)
        count += 1
    for link in system.articulation_link_components:
        link.wake_up()
    return count


@contextmanager
def sleeping_disabled(scene):
    """Context: :func:`disable_sleeping` on entry, every changed threshold put back on exit
    (a snapshot restore does not cover sleep thresholds)."""
    system = scene.physx_system
    saved = [(c, c.get_sleep_threshold()) for c in system.rigid_dynamic_components if not c.kinematic]
    arts = {id(link.articulation): link.articulation for link in system.articulation_link_components}
    saved += [(art, art.get_sleep_threshold()) for art in arts.values()]
    disable_sleeping(scene)
    try:
        yield
    finally:
        for body, threshold in saved:
            body.set_sleep_threshold(threshold)


def never_sleep(body) -> None:
    """Sleep threshold 0 and awake: ``body`` is a ``PhysxRigidDynamicComponent`` or an entity."""
    comp = body if hasattr(body, "set_sleep_threshold") else _dynamic_component(body)
    comp.set_sleep_threshold(0.0)
    comp.wake_up()


def anything_asleep(scene) -> bool:
    """True when some non-kinematic dynamic body or articulation link of ``scene`` sleeps."""
    system = scene.physx_system
    if any(c.is_sleeping for c in system.rigid_dynamic_components if not c.kinematic):
        return True
    return any(link.sleeping for link in system.articulation_link_components if not link.is_root)


def _dynamic_component(entity):
    import sapien.physx as px

    for comp in entity.components:
        if isinstance(comp, px.PhysxRigidDynamicComponent):
            return comp
    raise ValueError(f"entity {entity.name!r} has no dynamic PhysX body")
