"""Physics sanity of the procedural assets in SAPIEN 3 with the paper's settings.

* every item category settles upright and stays put on a plane (placement tolerances of
  the reference code: drop phase < 5 deg and < 5 mm sideways, then < 2 deg and < 0.1 mm);
* every articulated category: each joint opens and closes under a drive, closed within 1e-3;
* a mug dropped into an opened drawer rests inside it and the drawer closes; an item
  taller than the drawer's inner height blocks the close.
"""

import numpy as np
import pytest

sapien = pytest.importorskip("sapien")

from o2o_core.categories import HEAVY_CATEGORIES, ITEM_CATEGORIES
from sim_datagen.assets import Asset, AssetLibrary
from sim_datagen.assets import primitives as P
from sim_datagen.physics import (
    drive_to_limit,
    joint_qpos,
    load_articulated,
    load_item,
    make_scene,
    tilt_deg,
)

LIB = AssetLibrary()
DROP_STEPS, HOLD_STEPS = 1000, 1000          # 2 s to land and settle, 2 s to prove it stays
DROP_TILT_DEG, DROP_SHIFT = 5.0, 5e-3
HOLD_TILT_DEG, HOLD_SHIFT = 2.0, 1e-4
CLOSED_TOL = 1e-3


def _angle_deg(q0, q1) -> float:
    """Rotation angle between two wxyz quaternions, degrees."""
    d = abs(float(np.dot(q0, q1)))
    return float(np.degrees(2 * np.arccos(min(1.0, d))))


def _tippiest(category: str, among: int = 20) -> int:
    """Index of the tallest-for-its-footprint instance among the first ``among``."""
    ratios = [LIB.get(category, i).size[2] / LIB.get(category, i).size[:2].min() for i in range(among)]
    return int(np.argmax(ratios))


def test_items_settle_upright_and_stable():
    scene = make_scene()
    bodies = []
    for row, category in enumerate(ITEM_CATEGORIES):
        for col, index in enumerate(sorted({0, 1, _tippiest(category)})):
            asset = LIB.get(category, index)
            pose = sapien.Pose([0.6 * col, 0.6 * row, 0.01])          # placement start: 1 cm above
            bodies.append((asset.name, load_item(scene, asset, pose)))
    start = {name: (e.pose.p.copy(), e.pose.q.copy()) for name, e in bodies}
    for _ in range(DROP_STEPS):
        scene.step()
    landed = {name: (e.pose.p.copy(), e.pose.q.copy()) for name, e in bodies}
    for _ in range(HOLD_STEPS):
        scene.step()
    failures = []
    for name, e in bodies:
        p0, q0 = start[name]
        p1, q1 = landed[name]
        p2, q2 = e.pose.p, e.pose.q
        if _angle_deg(q0, q1) > DROP_TILT_DEG or np.abs(p1[:2] - p0[:2]).max() > DROP_SHIFT:
            failures.append(f"{name} moved while landing: {_angle_deg(q0, q1):.2f} deg, {p1 - p0}")
        if _angle_deg(q1, q2) > HOLD_TILT_DEG or np.abs(p2 - p1).max() > HOLD_SHIFT:
            failures.append(f"{name} not stable: {_angle_deg(q1, q2):.3f} deg, {np.abs(p2 - p1).max():.2e} m")
        if tilt_deg(e.pose) > DROP_TILT_DEG or abs(p2[2]) > 2e-3:
            failures.append(f"{name} not upright on the plane: tilt {tilt_deg(e.pose):.2f}, z {p2[2]:.4f}")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("category", HEAVY_CATEGORIES)
def test_every_joint_opens_and_closes(category):
    checked = 0
    for index in range(2):
        asset = LIB.get(category, index)
        scene = make_scene()
        art = load_articulated(scene, asset, sapien.Pose())
        for part in asset.parts:
            if part.joint is None:
                continue
            upper = drive_to_limit(art, part.joint, "upper")
            for _ in range(750):
                scene.step()
            opened = joint_qpos(art, part.joint)
            assert abs(opened - upper) < 1e-2, f"{asset.name} {part.joint}: opened to {opened}, limit {upper}"
            lower = drive_to_limit(art, part.joint, "lower")
            for _ in range(750):
                scene.step()
            closed = joint_qpos(art, part.joint)
            assert abs(closed - part.closed_qpos) < CLOSED_TOL and lower == pytest.approx(part.closed_qpos)
            checked += 1
    if category != "table":                      # tables may have no drawers at all
        assert checked > 0, f"no joints in the first {category} instances"


def _drawer_setup(item_height: float):
    """A cabinet drawer (opened) whose inner height and floor suit an item of that height."""
    for index in range(60):
        cabinet = LIB.get("cabinet", index)
        for part in cabinet.parts:
            if part.role != "drawer":
                continue
            s = part.up_surfaces[0]
            if s.clearance > item_height + 0.03 and min(s.hi[0] - s.lo[0], s.hi[1] - s.lo[1]) > 0.2:
                return cabinet, part, s
    raise AssertionError("no cabinet drawer in the first 60 instances fits the test item")


def _open_drawer(cabinet, part):
    scene = make_scene()
    art = load_articulated(scene, cabinet, sapien.Pose())
    drive_to_limit(art, part.joint, "upper")
    for _ in range(750):
        scene.step()
    link = next(l for l in art.links if l.name == part.link)
    return scene, art, link


def _close(scene, art, part, steps=1500):
    drive_to_limit(art, part.joint, "lower", stiffness=300.0, damping=150.0, force_limit=60.0)   # gently
    for _ in range(steps):
        scene.step()
    return joint_qpos(art, part.joint)


def test_mug_in_open_drawer_rests_inside_and_drawer_closes():
    mug = LIB.get("mug", 0)
    cabinet, part, surface = _drawer_setup(mug.size[2])
    scene, art, link = _open_drawer(cabinet, part)
    front = -0.05 - mug.size[0] / 2              # near the drawer front, fully outside the carcass
    spot = sapien.Pose([front, 0.0, surface.z + 0.005])
    item = load_item(scene, mug, link.entity_pose * spot)
    for _ in range(500):
        scene.step()
    local = (link.entity_pose.inv() * item.pose).p
    assert surface.lo[0] < local[0] < surface.hi[0] and surface.lo[1] < local[1] < surface.hi[1]
    assert abs(local[2] - surface.z) < 2e-3 and tilt_deg(item.pose) < 2.0, (local, tilt_deg(item.pose))
    closed = _close(scene, art, part)
    assert abs(closed - part.closed_qpos) < CLOSED_TOL, f"drawer stuck at {closed}"
    local = (link.entity_pose.inv() * item.pose).p
    assert abs(local[2] - surface.z) < 2e-3 and tilt_deg(item.pose) < 5.0, "mug fell over while closing"


def test_item_taller_than_drawer_blocks_closing():
    cabinet, part, surface = _drawer_setup(0.05)
    scene, art, link = _open_drawer(cabinet, part)
    opened = joint_qpos(art, part.joint)
    length = 0.5 * (opened - 0.02)
    width = 0.5 * (surface.hi[1] - surface.lo[1])
    height = surface.clearance + 0.04           # taller than the room above the drawer floor
    block = Asset("box", 0, 0, "procedural", "item", density=300.0,
                  visual_mesh=P.box_piece((0, 0, height / 2), (length, width, height)),
                  collision_parts=[P.box_piece((0, 0, height / 2), (length, width, height))])
    spot = sapien.Pose([surface.hi[0] - 0.01 - length / 2, 0.0, surface.z + 0.002])
    load_item(scene, block, link.entity_pose * spot)
    for _ in range(300):
        scene.step()
    closed = _close(scene, art, part)
    assert closed - part.closed_qpos > 0.01, f"drawer closed ({closed}) although the item is too tall"
