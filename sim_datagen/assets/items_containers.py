"""Open containers and boxes: mug, bowl, pot, bucket, trash_can, basket, box.

Real-world size ranges (metres, before any task scale; D = outer diameter at the rim,
L x W = footprint, H = height without handles):

==========  =======================  ==========  ==============================================
category    footprint                H           variety
==========  =======================  ==========  ==============================================
mug         D 0.07-0.10              0.08-0.12   taper, wall 4-7 mm, C handle (85 %) of varied reach
bowl        D 0.12-0.22              0.045-0.09  foot 35-55 % of rim, curvature, wall 3-6 mm
pot         D 0.16-0.28              0.08-0.18   two side lugs (loops 70 %, else bars)
bucket      D 0.20-0.34              0.18-0.32   bottom 62-78 % of rim, rolled rim bead, bail handle (height with it up to 0.4)
trash_can   D 0.20-0.34 round (60 %) 0.22-0.40   square 0.18-0.32 (40 %), taper
basket      L 0.20-0.40, W 0.14-0.30 0.08-0.20   rectangular (70 %) / round, arch handle (50 %)
box         L 0.08-0.35, W 0.06-0.30 0.04-0.25   closed; lid rim overhang (30 %)
==========  =======================  ==========  ==============================================

Collision: floor disk/slab + wall segments (cavities stay open), tube pieces for handles.
"""

from __future__ import annotations

import numpy as np

from . import primitives as P
from .items_common import (
    ItemGeometry,
    bail_path,
    horizontal_loop_path,
    open_box_container,
    open_round_container,
    radius_at,
    side_handle_path,
    with_tubes,
)
from .seeding import uniform as U

CERAMIC, PLASTIC, METAL, WICKER, CARDBOARD = 2300.0, 950.0, 2700.0, 400.0, 300.0


def make_mug(rng: np.random.Generator) -> ItemGeometry:
    r0 = U(rng, (0.035, 0.05))
    r1 = r0 * U(rng, (0.95, 1.12))
    h = U(rng, (0.08, 0.12))
    wall, floor = U(rng, (0.004, 0.007)), U(rng, (0.006, 0.012))
    outer = [(r0 * 0.93, 0.0), (r0, 0.006), (r1, h)]
    solid, parts = open_round_container(outer, wall, floor)
    meta = {"radius_bottom": r0, "radius_top": r1, "height": h, "handle": False}
    if rng.random() < 0.85:
        zc = h * U(rng, (0.45, 0.6))
        half = min(h * U(rng, (0.25, 0.35)), zc - 0.01)
        reach = U(rng, (0.02, 0.035))
        path = side_handle_path(radius_at(outer, zc) - wall / 2, zc, half, reach)
        visual, parts = with_tubes(solid, parts, [path], U(rng, (0.004, 0.007)))
        meta.update(handle=True, handle_reach=reach)
    else:
        visual = P.to_trimesh(solid)
    return ItemGeometry(visual, parts, CERAMIC, meta)


def make_bowl(rng: np.random.Generator) -> ItemGeometry:
    rim = U(rng, (0.06, 0.11))
    h = U(rng, (0.045, 0.09))
    foot = rim * U(rng, (0.35, 0.55))
    power = U(rng, (0.45, 0.8))
    zs = np.linspace(0, h, 6)
    outer = [(foot + (rim - foot) * (z / h) ** power, float(z)) for z in zs]
    wall, floor = U(rng, (0.003, 0.006)), U(rng, (0.004, 0.008))
    solid, parts = open_round_container(outer, wall, floor)
    return ItemGeometry(P.to_trimesh(solid), parts, CERAMIC,
                        {"radius_top": rim, "radius_foot": foot, "height": h})


def make_pot(rng: np.random.Generator) -> ItemGeometry:
    r = U(rng, (0.08, 0.14))
    h = U(rng, (0.08, 0.18))
    wall, floor = U(rng, (0.003, 0.006)), U(rng, (0.004, 0.008))
    outer = [(r, 0.0), (r, h)]
    solid, parts = open_round_container(outer, wall, floor)
    z = h * U(rng, (0.75, 0.9))
    tube = U(rng, (0.005, 0.008))
    loops = rng.random() < 0.7
    paths = []
    for d in (1.0, -1.0):
        if loops:
            paths.append(horizontal_loop_path(d * (r - wall / 2), z, U(rng, (0.025, 0.04)),
                                              U(rng, (0.02, 0.035)), d))
        else:
            x = np.linspace(r - wall / 2, r + U(rng, (0.03, 0.05)), 4)
            paths.append(np.stack([d * x, np.zeros(4), np.full(4, z)], axis=1))
    visual, parts = with_tubes(solid, parts, paths, tube)
    return ItemGeometry(visual, parts, METAL / 2, {"radius": r, "height": h, "loops": loops})


def make_bucket(rng: np.random.Generator) -> ItemGeometry:
    """A pail, unlike the round trash can: strongly tapered walls (bottom 62-78 % of the
    rim; trash cans 80-100 %), a rolled bead around the rim, and always a bail handle
    arching over the top from two pivots on the bead."""
    rt = U(rng, (0.10, 0.16))
    rb = rt * U(rng, (0.62, 0.78))
    h = U(rng, (0.18, 0.32))
    wall, floor = U(rng, (0.004, 0.007)), U(rng, (0.005, 0.01))
    bead = U(rng, (0.006, 0.012))
    z_bead = h - bead
    outer = [(rb, 0.0), (rb + (rt - rb) * (z_bead / h), z_bead), (rt + bead, z_bead + bead / 2), (rt, h)]
    solid, parts = open_round_container(outer, wall, floor)
    z_base = h - bead / 2
    path = bail_path(rt + bead - wall / 2, z_base, rt * U(rng, (0.6, 0.9)))
    visual, parts = with_tubes(solid, parts, [path], U(rng, (0.003, 0.005)))
    return ItemGeometry(visual, parts, PLASTIC, {"radius_top": rt, "radius_bottom": rb, "height": h,
                                                 "bead": bead, "bail": True})


def make_trash_can(rng: np.random.Generator) -> ItemGeometry:
    h = U(rng, (0.22, 0.40))
    wall, floor = U(rng, (0.004, 0.008)), U(rng, (0.006, 0.012))
    if rng.random() < 0.6:
        rt = U(rng, (0.10, 0.17))
        rb = rt * U(rng, (0.8, 1.0))
        solid, parts = open_round_container([(rb, 0.0), (rt, h)], wall, floor)
        meta = {"shape": "round", "radius_top": rt, "radius_bottom": rb, "height": h}
    else:
        side = U(rng, (0.18, 0.32))
        solid, parts = open_box_container(side, side * U(rng, (0.7, 1.0)), h, wall, floor)
        meta = {"shape": "square", "side": side, "height": h}
    return ItemGeometry(P.to_trimesh(solid), parts, PLASTIC, meta)


def make_basket(rng: np.random.Generator) -> ItemGeometry:
    h = U(rng, (0.08, 0.20))
    wall, floor = U(rng, (0.006, 0.012)), U(rng, (0.006, 0.012))
    if rng.random() < 0.7:
        length, width = U(rng, (0.20, 0.40)), U(rng, (0.14, 0.30))
        solid, parts = open_box_container(length, width, h, wall, floor)
        half, meta = length / 2 - wall / 2, {"shape": "rect", "length": length, "width": width}
    else:
        r = U(rng, (0.10, 0.18))
        outer = [(r * U(rng, (0.75, 0.95)), 0.0), (r, h)]
        solid, parts = open_round_container(outer, wall, floor)
        half, meta = r - wall / 2, {"shape": "round", "radius": r}
    meta.update(height=h, handle=False)
    if rng.random() < 0.5:
        path = bail_path(half, h - 0.005, U(rng, (0.08, 0.16)))
        visual, parts = with_tubes(solid, parts, [path], U(rng, (0.005, 0.008)))
        meta["handle"] = True
    else:
        visual = P.to_trimesh(solid)
    return ItemGeometry(visual, parts, WICKER, meta)


def make_box(rng: np.random.Generator) -> ItemGeometry:
    length, width = U(rng, (0.08, 0.35)), U(rng, (0.06, 0.30))
    h = U(rng, (0.04, 0.25))
    parts = [P.box_piece((0, 0, h / 2), (length, width, h))]
    solids = [P.box_solid((0, 0, h / 2), (length, width, h))]
    lid = rng.random() < 0.3
    if lid:
        lip, lid_h = U(rng, (0.003, 0.008)), min(U(rng, (0.01, 0.03)), h / 3)
        size = (length + 2 * lip, width + 2 * lip, lid_h)
        parts.append(P.box_piece((0, 0, h - lid_h / 2), size))
        solids.append(P.box_solid((0, 0, h - lid_h / 2), size))
        parts[0] = P.box_piece((0, 0, (h - lid_h) / 2), (length, width, h - lid_h))
    return ItemGeometry(P.to_trimesh(P.union(solids)), parts, CARDBOARD,
                        {"length": length, "width": width, "height": h, "lid": lid})


GENERATORS = {"mug": make_mug, "bowl": make_bowl, "pot": make_pot, "bucket": make_bucket,
              "trash_can": make_trash_can, "basket": make_basket, "box": make_box}
