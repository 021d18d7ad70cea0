"""Physics sanity sweeps over many procedural instances (``o2o assets check``).

* :func:`item_settles`: dropped 1 cm onto a plane, an item must land within the reference
  code's placement tolerances (< 5 deg, < 5 mm sideways) and then stay (< 2 deg, < 0.1 mm).
* :func:`joints_open_close`: every joint driven to its upper limit gets there (1 cm /
  0.01 rad) and driven closed ends within 1e-3 of its closed position.
"""

from __future__ import annotations

import numpy as np

from .drives import drive_to_limit, joint_qpos
from .loading import load_articulated, load_item
from .scene import make_scene


def _angle_deg(q0, q1) -> float:
    return float(np.degrees(2 * np.arccos(min(1.0, abs(float(np.dot(q0, q1)))))))


def item_settles(asset, drop_steps: int = 1000, hold_steps: int = 1000) -> str | None:
    """None when the item lands upright and stays; else the reason."""
    import sapien
    scene = make_scene()
    e = load_item(scene, asset, sapien.Pose([0, 0, 0.01]))
    p0, q0 = e.pose.p.copy(), e.pose.q.copy()
    for _ in range(drop_steps):
        scene.step()
    p1, q1 = e.pose.p.copy(), e.pose.q.copy()
    for _ in range(hold_steps):
        scene.step()
    p2, q2 = e.pose.p, e.pose.q
    if _angle_deg(q0, q1) > 5.0 or np.abs(p1[:2] - p0[:2]).max() > 5e-3:
        return f"moved while landing ({_angle_deg(q0, q1):.2f} deg, {np.abs(p1 - p0).max():.4f} m)"
    if _angle_deg(q1, q2) > 2.0 or np.abs(p2 - p1).max() > 1e-4:
        return f"not stable ({_angle_deg(q1, q2):.3f} deg, {np.abs(p2 - p1).max():.2e} m)"
    return None


def joints_open_close(asset, steps: int = 750) -> list[str]:
    """Reasons for every joint that does not open or close under a drive (empty: all fine)."""
    import sapien
    scene = make_scene()
    art = load_articulated(scene, asset, sapien.Pose())
    problems = []
    for part in asset.parts:
        if part.joint is None:
            continue
        upper = drive_to_limit(art, part.joint, "upper")
        for _ in range(steps):
            scene.step()
        opened = joint_qpos(art, part.joint)
        drive_to_limit(art, part.joint, "lower")
        for _ in range(steps):
            scene.step()
        closed = joint_qpos(art, part.joint)
        if abs(opened - upper) > 1e-2:
            problems.append(f"{part.joint} opened to {opened:.4f} of {upper:.4f}")
        if abs(closed - part.closed_qpos) > 1e-3:
            problems.append(f"{part.joint} closed at {closed:.5f}, not {part.closed_qpos}")
    return problems
