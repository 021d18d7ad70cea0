"""Closed bodies: bottle, can, jar, dispenser, kettle.

Real-world size ranges (metres, before any task scale; D = body diameter):

==========  ==============  ==========  ================================================
category    D               H           variety
==========  ==============  ==========  ================================================
bottle      0.05-0.09       0.18-0.32   shoulder height 55-75 %, neck 11-16 mm radius, cap
can         0.052-0.084     0.07-0.17   chamfered rims
jar         0.07-0.13       0.08-0.18   bulging body (vase / wide), wide mouth, overhanging lid, knob (50 %)
dispenser   0.06-0.09       0.13-0.22   round (60 %) / square body, pump neck + head + nozzle
kettle      0.14-0.20       0.16-0.28   domed lid with knob, spout, side (60 %) or top handle
==========  ==============  ==========  ================================================

Collision: one convex frustum per profile band (the bodies are closed), tube pieces for
spouts and handles, boxes for nozzles.
"""

from __future__ import annotations

import numpy as np

from . import primitives as P
from .items_common import (
    ItemGeometry,
    bail_path,
    closed_round_body,
    radius_at,
    side_handle_path,
    with_tubes,
)
from .seeding import uniform as U

GLASS, METAL_THIN, PLASTIC = 1200.0, 600.0, 700.0   # effective densities of closed (filled) bodies


def make_bottle(rng: np.random.Generator) -> ItemGeometry:
    r = U(rng, (0.025, 0.045))
    h = U(rng, (0.18, 0.32))
    zs = h * U(rng, (0.55, 0.75))
    rn = U(rng, (0.011, 0.016))
    shoulder = U(rng, (0.2, 0.5)) * (h - zs)
    cap_h = U(rng, (0.012, 0.02))
    outer = [(r * 0.9, 0.0), (r, 0.008), (r, zs), (rn, zs + shoulder), (rn, h - cap_h),
             (rn * 1.15, h - cap_h), (rn * 1.15, h)]
    solid, parts = closed_round_body(outer)
    return ItemGeometry(P.to_trimesh(solid), parts, GLASS / 2,
                        {"radius": r, "height": h, "shoulder_z": zs, "neck_radius": rn})


def make_can(rng: np.random.Generator) -> ItemGeometry:
    r = U(rng, (0.026, 0.042))
    h = U(rng, (0.07, 0.17))
    c = min(0.006, r * 0.15)
    outer = [(r - c, 0.0), (r, c), (r, h - c), (r - c, h)]
    solid, parts = closed_round_body(outer)
    return ItemGeometry(P.to_trimesh(solid), parts, METAL_THIN * 1.5, {"radius": r, "height": h})


def make_jar(rng: np.random.Generator) -> ItemGeometry:
    """A lidded jar, unlike any training item's profile: the body bulges (its widest ring
    lies above a narrower foot), the mouth is wide, and the lid overhangs the neck.

    Two profiles: ``vase`` (foot 60-80 % of the belly, belly at 40-60 % of the body
    height) and ``wide`` (foot 82-90 %, low belly at 20-35 %).  Mouth 72-92 % of the
    belly radius, lid 8-18 % wider than the mouth, knob on the lid (50 %).
    """
    r = U(rng, (0.035, 0.065))                      # belly (widest) radius
    body_h = U(rng, (0.06, 0.13))
    style = "vase" if rng.random() < 0.5 else "wide"
    if style == "vase":
        foot, belly_z = r * U(rng, (0.60, 0.80)), body_h * U(rng, (0.40, 0.60))
    else:
        foot, belly_z = r * U(rng, (0.82, 0.90)), body_h * U(rng, (0.20, 0.35))
    mouth = r * U(rng, (0.72, 0.92))
    neck_h = U(rng, (0.006, 0.015))
    lid_r, lid_h = mouth * U(rng, (1.08, 1.18)), U(rng, (0.012, 0.022))
    z_neck = body_h
    z_lid = z_neck + neck_h
    top = z_lid + lid_h
    outer = [(foot * 0.96, 0.0), (foot, 0.004), ((foot + r) / 2 + 0.1 * (r - foot), belly_z * 0.5),
             (r, belly_z), ((r + mouth) / 2 + 0.15 * (r - mouth), (belly_z + z_neck) / 2),
             (mouth, z_neck), (mouth, z_lid), (lid_r, z_lid), (lid_r, top - 0.003), (lid_r * 0.9, top)]
    knob = rng.random() < 0.5
    if knob:
        kr, kh = U(rng, (0.008, 0.016)), U(rng, (0.008, 0.016))
        outer += [(kr, top), (kr, top + kh)]
    solid, parts = closed_round_body(outer)
    return ItemGeometry(P.to_trimesh(solid), parts, GLASS / 2,
                        {"style": style, "radius": r, "foot_radius": foot, "mouth_radius": mouth,
                         "lid_radius": lid_r, "height": outer[-1][1], "knob": knob})


def make_dispenser(rng: np.random.Generator) -> ItemGeometry:
    hb = U(rng, (0.10, 0.16))
    neck_r, neck_h = U(rng, (0.010, 0.014)), U(rng, (0.02, 0.04))
    head_r, head_h = U(rng, (0.012, 0.018)), U(rng, (0.015, 0.02))
    if rng.random() < 0.6:
        r = U(rng, (0.03, 0.045))
        body, parts = closed_round_body([(r * 0.95, 0.0), (r, 0.006), (r, hb - 0.012), (r * 0.6, hb)])
        shape = "round"
    else:
        r = U(rng, (0.03, 0.045))
        depth = r * U(rng, (0.6, 1.0))
        body = P.box_solid((0, 0, hb / 2), (2 * r, 2 * depth, hb))
        parts = [P.box_piece((0, 0, hb / 2), (2 * r, 2 * depth, hb))]
        shape = "square"
    neck = P.disk_piece(neck_r, hb - 0.002, hb + neck_h)
    head = P.disk_piece(head_r, hb + neck_h, hb + neck_h + head_h)
    length = U(rng, (0.03, 0.05))
    nozzle = P.box_piece((head_r + length / 2 - 0.005, 0, hb + neck_h + head_h * 0.6),
                         (length, 0.01, head_h * 0.5))
    parts += [neck, head, nozzle]
    solid = P.union([body] + [P.hull_solid(p) for p in (neck, head, nozzle)])
    return ItemGeometry(P.to_trimesh(solid), parts, PLASTIC,
                        {"shape": shape, "body_height": hb, "nozzle": length})


def make_kettle(rng: np.random.Generator) -> ItemGeometry:
    r = U(rng, (0.07, 0.10))
    h = U(rng, (0.14, 0.22))
    rt = r * U(rng, (0.55, 0.8))
    outer = [(r * 0.92, 0.0), (r, 0.01), (r, h * 0.55), ((r + rt) / 2, h * 0.85), (rt, h), (rt * 0.5, h * 1.04),
             (0.012, h * 1.04), (0.012, h * 1.1), (0.0, h * 1.1)]
    # the knob's last point is on the axis: drop it from the profile (revolved_body closes it)
    solid, parts = closed_round_body(outer[:-1])
    tube = U(rng, (0.006, 0.01))
    z0 = h * U(rng, (0.3, 0.45))
    spout_len = U(rng, (0.05, 0.09))
    t = np.linspace(0, 1, 5)
    spout = np.stack([r - 0.01 + spout_len * t, np.zeros(5), z0 + (h * 0.75 - z0) * t ** 0.7], 1)
    paths = [spout]
    side = rng.random() < 0.6
    if side:
        zc = h * 0.5
        paths.append(side_handle_path(-(radius_at(outer, zc) - 0.005), zc, h * 0.28,
                                      U(rng, (0.03, 0.05)), direction=-1.0))
    else:
        paths.append(bail_path(rt * 0.9, h * 0.95, U(rng, (0.05, 0.08)), along_y=True))
    visual, parts = with_tubes(solid, parts, paths, tube)
    return ItemGeometry(visual, parts, METAL_THIN, {"radius": r, "height": h, "side_handle": side})


GENERATORS = {"bottle": make_bottle, "can": make_can, "jar": make_jar, "dispenser": make_dispenser,
              "kettle": make_kettle}
