"""Joint drives and pose checks for articulated assets and items (physics sanity, envs)."""

from __future__ import annotations

import numpy as np

# With these gains every joint of the procedural library reaches its limits
# (`o2o assets check --count 12`: 72 articulated instances, 99 joints, 0 failures); an
# over-damped drive aimed exactly at a limit creeps and stalls ~1 mm short, so
# drive_to_limit aims a little beyond the limit and lets the joint limit stop it.
DRIVE_STIFFNESS = 1000.0
DRIVE_DAMPING = 100.0
DRIVE_FORCE_LIMIT = 100.0
#: How far beyond a limit drive_to_limit aims (metres for prismatic, radians for revolute).
LIMIT_OVERSHOOT = {"prismatic": 0.02, "revolute": 0.1}


def joint_by_name(art, name: str):
    """The active joint called ``name`` (``ValueError`` listing the joints otherwise)."""
    for j in art.active_joints:
        if j.name == name:
            return j
    raise ValueError(f"{art.name} has no joint {name!r}; joints: {[j.name for j in art.active_joints]}")


def drive_joint(art, name: str, target: float, stiffness: float = DRIVE_STIFFNESS,
                damping: float = DRIVE_DAMPING, force_limit: float = DRIVE_FORCE_LIMIT) -> None:
    """PD drive on one joint towards ``target`` (metres or radians)."""
    joint = joint_by_name(art, name)
    joint.set_drive_properties(stiffness, damping, force_limit, "force")
    joint.set_drive_target(float(target))


def drive_to_limit(art, name: str, which: str, stiffness: float = DRIVE_STIFFNESS,
                   damping: float = DRIVE_DAMPING, force_limit: float = DRIVE_FORCE_LIMIT) -> float:
    """Drive joint ``name`` to its ``'lower'`` (closed) or ``'upper'`` (open) limit.

    Aims :data:`LIMIT_OVERSHOOT` beyond the limit so the limit itself stops the joint
    (exact closing); returns the limit value.
    """
    if which not in ("lower", "upper"):
        raise ValueError(f"which must be 'lower' or 'upper', got {which!r}")
    joint = joint_by_name(art, name)
    lo, hi = (float(v) for v in np.asarray(joint.limit).reshape(-1)[:2])
    margin = LIMIT_OVERSHOOT["prismatic" if joint.type == "prismatic" else "revolute"]
    target = lo - margin if which == "lower" else hi + margin
    drive_joint(art, name, target, stiffness, damping, force_limit)
    return lo if which == "lower" else hi


def release_joint(art, name: str) -> None:
    """Turn a joint's drive off (free, only its damping left)."""
    joint = joint_by_name(art, name)
    joint.set_drive_properties(0.0, joint.damping, 0.0, "force")


def joint_qpos(art, name: str) -> float:
    """Current position of joint ``name``."""
    names = [j.name for j in art.active_joints]
    if name not in names:
        raise ValueError(f"{art.name} has no joint {name!r}; joints: {names}")
    return float(art.qpos[names.index(name)])


def set_joint_qpos(art, name: str, value: float) -> None:
    """Teleport one joint to ``value`` (zero velocity)."""
    names = [j.name for j in art.active_joints]
    qpos = np.asarray(art.qpos, dtype=np.float32).copy()
    qpos[names.index(joint_by_name(art, name).name)] = value
    art.set_qpos(qpos)
    art.set_qvel(np.zeros_like(qpos))


def tilt_deg(pose) -> float:
    """Angle in degrees between a body's z axis and the world z axis."""
    R = np.asarray(pose.to_transformation_matrix())[:3, :3]
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))
