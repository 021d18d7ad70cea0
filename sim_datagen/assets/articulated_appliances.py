"""Appliances: microwave, refrigerator, safe, washing_machine.

Real-world size ranges (metres; D = depth along the front axis x, W = width along y):

===============  ==========  ==========  ==========  ==========================================
category         D           W           H           variety
===============  ==========  ==========  ==========  ==========================================
microwave        0.30-0.45   0.40-0.60   0.25-0.36   control panel 8-14 cm, door hinge side,
                                                     glass plate (50 %)
refrigerator     0.55-0.75   0.50-0.80   0.80-1.90   single door / top freezer / bottom freezer
                                                     drawer; 1-4 shelves; walls 4-6 cm
safe             0.30-0.50   0.30-0.60   0.30-0.70   walls 3-6 cm, door 4-7 cm, shelf (50 %)
washing_machine  0.50-0.65   0.55-0.65   0.80-0.90   round opening r 0.15-0.20 in the front
                                                     panel, round door, drum floor
===============  ==========  ==========  ==========  ==========================================

Round parts (washing machine opening and door) are watertight round visual meshes; their
collision is a stack of horizontal box strips (links are boxes only).
"""

from __future__ import annotations

import numpy as np
import trimesh

from . import primitives as P
from .articulated_parts import ArticulatedBuilder, box, split_heights
from .articulated_spec import ArticulatedSpec
from .seeding import uniform as U

STEEL_SHEET, PLASTIC_SHELL = 900.0, 500.0     # effective densities of hollow appliances


def make_microwave(rng: np.random.Generator) -> tuple[ArticulatedSpec, float, dict]:
    D, W, H = U(rng, (0.30, 0.45)), U(rng, (0.40, 0.60)), U(rng, (0.25, 0.36))
    t = U(rng, (0.01, 0.02))
    b = ArticulatedBuilder()
    x0, x1, y0, y1, z0, z1 = b.carcass(D, W, H, t)
    panel = U(rng, (0.08, 0.14))
    # control block on the viewer's right (+y), door hinged on the left (-y), as usual
    b.body.boxes.append(box(x0, x1, y1 - panel, y1, z0, z1))
    yb = y1 - panel
    if rng.random() < 0.5:
        b.body.boxes.append(box(x0 + 0.02, x1 - 0.03, y0 + 0.02, yb - 0.02, z0, z0 + 0.006))   # glass plate
        floor = z0 + 0.006
    else:
        floor = z0
    b.floor_surface(x0, x1, y0, yb, floor, z1 - floor)
    b.door((y0, yb, z0 - t, z1 + t), x1, False, rng, thickness=U(rng, (0.02, 0.035)), max_angle=U(rng, (1.5, 1.9)))
    return b.spec(), STEEL_SHEET, {"depth": D, "width": W, "height": H, "panel": panel}


def make_refrigerator(rng: np.random.Generator) -> tuple[ArticulatedSpec, float, dict]:
    D, W, H = U(rng, (0.55, 0.75)), U(rng, (0.50, 0.80)), U(rng, (0.80, 1.90))
    t = U(rng, (0.04, 0.06))
    base = U(rng, (0.03, 0.08))
    b = ArticulatedBuilder()
    x0, x1, y0, y1, z0, z1 = b.carcass(D, W, H, t, base)
    hinge_plus_y = bool(rng.random() < 0.5)
    door_t = U(rng, (0.04, 0.06))
    style = rng.choice(["single", "top_freezer", "bottom_freezer"], p=[0.3, 0.5, 0.2])
    inner = z1 - z0
    # compartments: (inner bottom, inner top, kind, door bottom, door top); doors meet
    # in the middle of the divider so sibling links never overlap
    if style == "single" or inner < 0.6:
        style = "single"
        compartments = [(z0, z1, "door", z0 - t, z1 + t)]
    else:
        split = inner * U(rng, (0.25, 0.35))
        if style == "top_freezer":
            zc = z1 - split
            compartments = [(z0, zc - t / 2, "door", z0 - t, zc), (zc + t / 2, z1, "door", zc, z1 + t)]
        else:
            zc = z0 + split
            compartments = [(z0, zc - t / 2, "drawer", 0, 0), (zc + t / 2, z1, "door", zc, z1 + t)]
        b.horizontal_board(x0, x1, y0, y1, zc + t / 2, t)
    shelves = 0
    for lo, hi, kind, door_lo, door_hi in compartments:
        opening = (y0, y1, lo, hi)
        if kind == "drawer":
            b.drawer(opening, x1, (x1 - x0) * 0.8, rng, wall=0.015, front=0.04)
            continue
        b.door((y0 - t, y1 + t, door_lo, door_hi), x1, hinge_plus_y, rng, thickness=door_t,
               max_angle=U(rng, (1.5, 2.0)))
        count = int(rng.integers(1, 5)) if hi - lo > 0.45 else int(rng.integers(0, 2))
        count = max(0, min(count, int((hi - lo) // 0.15) - 1))
        shelves += count
        if count == 0:
            b.floor_surface(x0, x1, y0, y1, lo, hi - lo)
            continue
        gaps = split_heights(rng, hi - lo, count + 1, 0.12)
        levels = np.cumsum([lo] + gaps)
        b.floor_surface(x0, x1, y0, y1, lo, gaps[0])
        for k in range(1, count + 1):
            b.shelf(x0, x1 - 0.02, y0, y1, float(levels[k]), 0.012, gaps[k] - 0.012)
    return b.spec(), PLASTIC_SHELL, {"depth": D, "width": W, "height": H, "style": str(style),
                                     "shelves": shelves}


def make_safe(rng: np.random.Generator) -> tuple[ArticulatedSpec, float, dict]:
    D, W, H = U(rng, (0.30, 0.50)), U(rng, (0.30, 0.60)), U(rng, (0.30, 0.70))
    t = U(rng, (0.03, 0.06))
    b = ArticulatedBuilder()
    x0, x1, y0, y1, z0, z1 = b.carcass(D, W, H, t)
    shelf = H > 0.4 and rng.random() < 0.5
    if shelf:
        zs = z0 + (z1 - z0) * U(rng, (0.4, 0.6))
        b.floor_surface(x0, x1, y0, y1, z0, zs - 0.01 - z0)
        b.shelf(x0, x1 - 0.01, y0, y1, zs, 0.01, z1 - zs)
    else:
        b.floor_surface(x0, x1, y0, y1, z0, z1 - z0)
    door_t = U(rng, (0.04, 0.07))
    knob = [box(door_t, door_t + 0.03, -(y1 - y0) / 2 - 0.02, -(y1 - y0) / 2 + 0.02, (z1 - z0) * 0.55 - 0.02,
                (z1 - z0) * 0.55 + 0.02)]
    hinge_plus_y = bool(rng.random() < 0.5)
    if not hinge_plus_y:
        knob = [box(door_t, door_t + 0.03, (y1 - y0) / 2 - 0.02, (y1 - y0) / 2 + 0.02,
                    (z1 - z0) * 0.55 - 0.02, (z1 - z0) * 0.55 + 0.02)]
    b.door((y0, y1, z0, z1), x1, hinge_plus_y, rng, thickness=door_t, handle=False, boxes_extra=knob,
           max_angle=U(rng, (1.4, 1.8)))
    return b.spec(), STEEL_SHEET * 2, {"depth": D, "width": W, "height": H, "wall": t, "shelf": shelf}


def _strips(yc: float, zc: float, radius: float, count: int):
    """Horizontal strips across a disk: [(z_lo, z_hi, half_chord at the strip's middle)]."""
    edges = np.linspace(zc - radius, zc + radius, count + 1)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        dz = (lo + hi) / 2 - zc
        out.append((float(lo), float(hi), float(np.sqrt(max(radius**2 - dz**2, 0.0)))))
    return out


def make_washing_machine(rng: np.random.Generator) -> tuple[ArticulatedSpec, float, dict]:
    D, W, H = U(rng, (0.50, 0.65)), U(rng, (0.55, 0.65)), U(rng, (0.80, 0.90))
    t = 0.02
    b = ArticulatedBuilder()
    x0, x1, y0, y1, z0, z1 = b.carcass(D, W, H, t, back=t)
    R = U(rng, (0.15, 0.20))
    zc = H * U(rng, (0.42, 0.5))
    yc = 0.0
    ft = 0.03                                  # front panel thickness
    fx0, fx1 = x1 - ft, x1
    box_visuals = [bx.mesh() for bx in b.body.boxes]
    panel = [box(fx0, fx1, y0, y1, z0, zc - R), box(fx0, fx1, y0, y1, zc + R, z1)]
    for lo, hi, c in _strips(yc, zc, R, 8):
        panel += [box(fx0, fx1, y0, yc - c, lo, hi), box(fx0, fx1, yc + c, y1, lo, hi)]
    b.body.boxes += panel
    drum_floor = zc - R
    b.horizontal_board(x0, fx0, y0, y1, drum_floor, 0.02)
    b.floor_surface(x0, fx0, yc - R, yc + R, drum_floor, 2 * R)
    hole = trimesh.creation.cylinder(R, ft + 0.02, sections=48,
                                     transform=_x_axis_transform((fx0 + fx1) / 2, yc, zc))
    solid_panel = P.box_solid(((fx0 + fx1) / 2, 0, (z0 + z1) / 2), (ft, y1 - y0, z1 - z0))
    panel_visual = P.to_trimesh(solid_panel - P.hull_solid(hole))
    floor_visual = b.body.boxes[-1].mesh()
    b.body.visuals = box_visuals + [panel_visual, floor_visual]
    # the round door: hinge on the +y side of the opening
    Rd = R + U(rng, (0.02, 0.04))
    dt = U(rng, (0.04, 0.07))
    door_boxes = []
    for lo, hi, c in _strips(-Rd, 0.0, Rd, 6):
        door_boxes.append(box(0, dt, -Rd - c, -Rd + c, lo, hi))
    door = b.door((yc - Rd, yc + Rd, zc - Rd, zc + Rd), x1, True, rng, thickness=dt, handle=False,
                  max_angle=U(rng, (1.5, 1.9)))
    # re-centre the door geometry on the opening centre: its frame sits at the hinge bottom
    door.boxes = [box(0, dt, bx.center[1] - bx.size[1] / 2, bx.center[1] + bx.size[1] / 2,
                      bx.center[2] - bx.size[2] / 2 + Rd, bx.center[2] + bx.size[2] / 2 + Rd)
                  for bx in door_boxes]
    door.visuals = [trimesh.creation.cylinder(Rd, dt, sections=48, transform=_x_axis_transform(dt / 2, -Rd, Rd))]
    return b.spec(), STEEL_SHEET, {"depth": D, "width": W, "height": H, "opening_radius": R,
                                   "opening_center_z": zc}


def _x_axis_transform(x: float, y: float, z: float) -> np.ndarray:
    """4x4 turning a z-axis cylinder onto the x axis, centred at (x, y, z)."""
    T = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])
    T[:3, 3] = (x, y, z)
    return T


GENERATORS = {"microwave": make_microwave, "refrigerator": make_refrigerator, "safe": make_safe,
              "washing_machine": make_washing_machine}
