"""Shared pose and contact checks for the task environments.

All poses are SAPIEN world poses (z up, metres); quaternions are SAPIEN's ``wxyz``.
Stability is judged by pose tolerances (position, rotation), never by PhysX sleeping
or velocities: some contact configurations keep rocking at tiny amplitude forever
(docs/architecture.md).  The thresholds are the reference code's.

A note on angles: the reference code compares ``Quaternion.absolute_distance(q0, q1)
/ pi * 180`` with its thresholds, which is a chord distance between quaternions (about
half the rotation angle), not an angle.  We compare the true rotation angle with the
thresholds the paper states (5 deg, 2 deg, 1 deg), which is stricter by about 2x.
"""

from __future__ import annotations

import math

import numpy as np

from o2o_core.geometry.rotations import quat_wxyz_to_matrix


def rotation_angle_deg(q0, q1) -> float:
    """Angle in degrees of the rotation between unit quaternions ``q0`` and ``q1`` (wxyz)."""
    a = np.asarray(q0, dtype=np.float64)
    b = np.asarray(q1, dtype=np.float64)
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    if float(a @ b) < 0:
        b = -b
    # chord form |a - b| = 2 sin(theta / 4): exact near zero, where acos(a . b) of float32
    # quaternions reads ~0.04 deg for two copies of the same orientation
    chord = float(np.linalg.norm(a - b))
    return float(np.degrees(4.0 * np.arcsin(min(1.0, chord / 2.0))))


def tilt_cos(q0, q1) -> float:
    """Cosine of the angle between the body z axes of orientations ``q0`` and ``q1`` (wxyz)."""
    return float(np.dot(quat_wxyz_to_matrix(q0)[:, 2], quat_wxyz_to_matrix(q1)[:, 2]))


class PoseWatch:
    """Tracks one body's pose against a reference pose taken at construction.

    ``exceeded(...)`` returns a reason string as soon as the current pose leaves the
    tolerance box, else ``None``.  It runs once per simulation step, so it works on plain
    floats (a few microseconds) and compares rotations in chord space:
    angle > a  <=>  |q - q0| > 2 sin(a / 4) (with the sign of q chosen to match q0).
    """

    def __init__(self, entity):
        self.entity = entity
        self._body = rigid_component(entity)
        pose = self._body.entity_pose
        self.p0 = [float(v) for v in pose.p]
        q = np.asarray(pose.q, dtype=np.float64)
        self.q0 = (q / np.linalg.norm(q)).tolist()
        self._chord_for: dict[float, float] = {}

    def _chord_limit(self, max_rot_deg: float) -> float:
        limit = self._chord_for.get(max_rot_deg)
        if limit is None:
            limit = self._chord_for[max_rot_deg] = 2.0 * math.sin(math.radians(max_rot_deg) / 4.0)
        return limit

    def exceeded(self, max_rot_deg: float, max_xy: float | None = None,
                 max_xyz: float | None = None, min_z: float | None = None) -> str | None:
        pose = self._body.entity_pose
        x, y, z = pose.p.tolist()
        x0, y0, z0 = self.p0
        if min_z is not None and z < min_z:
            return "fell"
        dx, dy = abs(x - x0), abs(y - y0)
        if max_xy is not None and (dx > max_xy or dy > max_xy):
            return "drift"
        if max_xyz is not None and (dx > max_xyz or dy > max_xyz or abs(z - z0) > max_xyz):
            return "moved"
        w, i, j, k = pose.q.tolist()
        w0, i0, j0, k0 = self.q0
        if w * w0 + i * i0 + j * j0 + k * k0 < 0:
            w, i, j, k = -w, -i, -j, -k
        chord = math.sqrt((w - w0) ** 2 + (i - i0) ** 2 + (j - j0) ** 2 + (k - k0) ** 2)
        if chord > self._chord_limit(max_rot_deg):
            return "rotated"
        return None


    def moved_since_last(self, max_rot_deg: float, max_move: float) -> bool:
        """True when the body moved >= ``max_move`` (any axis) or turned >= ``max_rot_deg``
        since the last call (or construction); the current pose becomes the reference."""
        pose = self._body.entity_pose
        p = pose.p.tolist()
        w, i, j, k = pose.q.tolist()
        w0, i0, j0, k0 = self.q0
        if w * w0 + i * i0 + j * j0 + k * k0 < 0:
            w, i, j, k = -w, -i, -j, -k
        chord = math.sqrt((w - w0) ** 2 + (i - i0) ** 2 + (j - j0) ** 2 + (k - k0) ** 2)
        moved = (max(abs(a - b) for a, b in zip(p, self.p0)) >= max_move
                 or chord >= self._chord_limit(max_rot_deg))
        self.p0, self.q0 = p, [w, i, j, k]
        return moved


def rigid_component(entity):
    """The PhysX rigid-body component of a SAPIEN entity (dynamic, static or link)."""
    import sapien.physx as px

    for comp in entity.components:
        if isinstance(comp, px.PhysxRigidBaseComponent):
            return comp
    raise ValueError(f"entity {entity.name!r} has no PhysX rigid body")


def _contacts_of(scene, entity):
    """Yield (other body, contact) for every contact of ``entity``'s rigid body after the last step."""
    body = rigid_component(entity)
    for contact in scene.get_contacts():
        b0, b1 = contact.bodies
        if b0 is body:
            yield b1, contact
        elif b1 is body:
            yield b0, contact


def contact_partners(scene, entity, min_impulse_sq: float | None = 1e-4,
                     max_penetration: float = 1e-3) -> set[str]:
    """Names of entities touching ``entity`` after the last step.

    A contact counts when one of its points has squared impulse above ``min_impulse_sq``
    (the reference code's rule; None: ignore impulses, e.g. where resting contact is
    expected) or penetrates deeper than ``max_penetration`` metres.
    """
    partners: set[str] = set()
    for other, contact in _contacts_of(scene, entity):
        for point in contact.points:
            imp = np.asarray(point.impulse)
            pushed = min_impulse_sq is not None and float(imp @ imp) > min_impulse_sq
            if pushed or point.separation < -max_penetration:
                partners.add(other.entity.name)
                break
    return partners


def touching(scene, entity, other_name: str, max_separation: float = 1e-3) -> bool:
    """True when ``entity`` and the entity called ``other_name`` touch after the last step.

    Resting contact carries an impulse of only m g dt per step (0.005 N s for a 0.25 kg
    mug at 1/500 s), below :func:`contact_partners`' start-collision threshold, so this
    test asks for any contact point closer than ``max_separation`` with a push.
    """
    for other, contact in _contacts_of(scene, entity):
        if other.entity.name != other_name:
            continue
        for point in contact.points:
            if point.separation <= max_separation and float(np.linalg.norm(point.impulse)) > 0.0:
                return True
    return False


def resting_partners(scene, entity, max_separation: float = 1e-3) -> set[str]:
    """Names of the entities ``entity`` rests on or leans against, after one more step.

    The body is woken first (PhysX reports no contacts for a sleeping pair) and stepped
    once; a partner counts with a contact point closer than ``max_separation`` that
    carries an impulse (resting contact: about m g dt).
    """
    rigid_component(entity).wake_up()
    scene.step()
    partners: set[str] = set()
    for other, contact in _contacts_of(scene, entity):
        for point in contact.points:
            if point.separation <= max_separation and float(np.linalg.norm(point.impulse)) > 0.0:
                partners.add(other.entity.name)
                break
    return partners


def body_under(scene, point, above: float = 5e-3, depth: float = 0.03) -> str | None:
    """Entity name of the first collision body straight below world ``point`` [3].

    A ray starts ``above`` metres over the point (scan points lie on visual meshes, a
    hair off the collision shapes) and looks ``above + depth`` metres down; None if it
    hits nothing.  Call it before the acting object is added.
    """
    origin = np.asarray(point, dtype=np.float32) + np.array([0.0, 0.0, above], dtype=np.float32)
    hit = scene.physx_system.raycast(origin, np.array([0.0, 0.0, -1.0], dtype=np.float32), above + depth)
    if hit is None or hit.component is None or hit.component.entity is None:
        return None
    return hit.component.entity.name


def contact_impulses(scene, entity) -> dict[str, float]:
    """Total contact impulse magnitude per partner entity name after the last step."""
    body = rigid_component(entity)
    out: dict[str, float] = {}
    for contact in scene.get_contacts():
        b0, b1 = contact.bodies
        if b0 is not body and b1 is not body:
            continue
        other = b1 if b0 is body else b0
        total = sum(float(np.linalg.norm(pt.impulse)) for pt in contact.points)
        out[other.entity.name] = out.get(other.entity.name, 0.0) + total
    return out


def all_asleep(scene) -> bool:
    """True when every dynamic rigid body and articulation link of ``scene`` sleeps.

    A sleeping PhysX body keeps its pose until something wakes it, so once everything
    sleeps further steps change nothing: an exact shortcut for "keep stepping and watch".
    Kinematic bodies never sleep in PhysX's sense and are ignored.
    """
    system = scene.physx_system
    for comp in system.rigid_dynamic_components:
        if comp.kinematic:
            continue
        if not comp.is_sleeping:
            return False
    for link in system.articulation_link_components:
        if not link.is_root and not link.sleeping:
            return False
    return True


def settle(scene, entities, still_steps: int, max_steps: int, max_step_move: float = 1e-5,
           max_step_rot_deg: float = 1e-2, extra_still=None, use_sleep: bool = True) -> tuple[bool, int]:
    """Step ``scene`` until ``entities`` stay still, as the reference code does.

    "Still" for one step: every entity moved less than ``max_step_move`` (any axis) and
    rotated less than ``max_step_rot_deg`` since the previous step, and ``extra_still()``
    (optional, e.g. joint positions at target) is true.  Succeeds after ``still_steps``
    consecutive still steps, or early once every body sleeps (nothing can move any more)
    and ``extra_still()`` holds.  Returns (settled, steps taken).
    """
    watches = [PoseWatch(e) for e in entities]
    still = 0
    for step in range(1, max_steps + 1):
        scene.step()
        ok = True
        for watch in watches:
            if watch.moved_since_last(max_step_rot_deg, max_step_move):
                ok = False
        if ok and extra_still is not None:
            ok = bool(extra_still())
        still = still + 1 if ok else 0
        if still >= still_steps:
            return True, step
        if use_sleep and ok and step % 50 == 0 and all_asleep(scene):
            return True, step
    return False, max_steps
