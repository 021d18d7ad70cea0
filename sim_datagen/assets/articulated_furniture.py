"""Furniture: cabinet (storage furniture) and table.

Real-world size ranges (metres; D = depth along the front axis x, W = width along y):

==========  ==========  ==========  ==========  ===============================================
category    D           W           H           variety
==========  ==========  ==========  ==========  ===============================================
cabinet     0.35-0.60   0.40-1.20   0.40-1.40   1-2 columns, 1-4 rows of drawers (inner height
                                                and depth vary) or doors with 0-2 shelves, plinth
table       0.50-0.90   0.60-1.60   0.45-0.80   top 2-5 cm, 4 legs, apron drawers (40 %)
==========  ==========  ==========  ==========  ===============================================
"""

from __future__ import annotations

import numpy as np

from .articulated_parts import OPEN_CLEARANCE, ArticulatedBuilder, box, split_heights
from .articulated_spec import ArticulatedSpec, UpSurface
from .seeding import uniform as U

WOOD = 600.0


def make_cabinet(rng: np.random.Generator) -> tuple[ArticulatedSpec, float, dict]:
    D, W, H = U(rng, (0.35, 0.60)), U(rng, (0.40, 1.20)), U(rng, (0.40, 1.40))
    t = U(rng, (0.015, 0.025))
    base = U(rng, (0.0, 0.08)) if rng.random() < 0.6 else 0.0
    b = ArticulatedBuilder()
    x0, x1, y0, y1, z0, z1 = b.carcass(D, W, H, t, base)
    columns = 1 if W < 0.7 else int(rng.integers(1, 3))
    col_edges = np.linspace(y0, y1, columns + 1)
    for c in range(1, columns):
        b.vertical_board(x0, x1, col_edges[c], z0, z1, t)
    inner_h = z1 - z0
    max_rows = int(np.clip(inner_h // 0.16, 1, 4))
    layout = []
    for c in range(columns):
        rows = int(rng.integers(1, max_rows + 1))
        heights = split_heights(rng, inner_h - (rows - 1) * t, rows, min(0.12, inner_h / rows))
        z = z0
        ya = col_edges[c] + (t / 2 if c > 0 else 0.0)
        yb = col_edges[c + 1] - (t / 2 if c < columns - 1 else 0.0)
        for r, h in enumerate(heights):
            if r > 0:
                b.horizontal_board(x0, x1, ya, yb, z, t)
            opening = (ya, yb, z, z + h)
            kind = "drawer" if rng.random() < (0.75 if h < 0.35 else 0.25) else "door"
            if kind == "drawer":
                depth = (x1 - x0) * U(rng, (0.6, 0.95)) - 0.02
                b.drawer(opening, x1, depth, rng)
            else:
                # side by side columns: hinge on the carcass side so neighbouring doors
                # never swing into each other; one column: either side
                hinge_plus_y = bool(rng.random() < 0.5) if columns == 1 else c == columns - 1
                b.door(opening, x1, hinge_plus_y, rng)
                _door_compartment(b, rng, x0, x1 - 0.002, ya, yb, z, z + h, t)
            layout.append({"column": c, "row": r, "kind": kind, "height": h})
            z += h + t
    return b.spec(), WOOD, {"depth": D, "width": W, "height": H, "layout": layout}


def _door_compartment(b: ArticulatedBuilder, rng, x0, x1, y0, y1, z0, z1, t):
    """Floor surface and 0-2 shelves inside a door compartment (every gap >= 10 cm)."""
    h = z1 - z0
    board = t * 0.8
    most = int(np.clip((h - 0.10) // (0.10 + board), 0, 2))
    shelves = int(rng.integers(0, most + 1)) if h > 0.3 else 0
    gaps = split_heights(rng, h - shelves * board, shelves + 1, 0.10)
    z = z0
    b.floor_surface(x0, x1, y0, y1, z0, gaps[0])
    for k in range(shelves):
        z += gaps[k] + board                       # top of shelf k
        b.shelf(x0, x1 - 0.01, y0, y1, z, board, gaps[k + 1])


def make_table(rng: np.random.Generator) -> tuple[ArticulatedSpec, float, dict]:
    D, W, H = U(rng, (0.50, 0.90)), U(rng, (0.60, 1.60)), U(rng, (0.45, 0.80))
    top = U(rng, (0.02, 0.05))
    leg = U(rng, (0.03, 0.07))
    inset = U(rng, (0.0, 0.06))
    b = ArticulatedBuilder()
    b.body.boxes.append(box(-D / 2, D / 2, -W / 2, W / 2, H - top, H))
    lx, ly = D / 2 - inset - leg / 2, W / 2 - inset - leg / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.body.boxes.append(box(sx * lx - leg / 2, sx * lx + leg / 2, sy * ly - leg / 2, sy * ly + leg / 2,
                                    0, H - top))
    b.body.up_surfaces.append(UpSurface(H, (-D / 2, -W / 2), (D / 2, W / 2), OPEN_CLEARANCE))
    drawers = 0
    if rng.random() < 0.4:
        drawers = int(rng.integers(1, 3))
        dh = U(rng, (0.08, 0.14))
        t = 0.015
        xf, xb = lx - leg / 2, -lx + leg / 2
        ya, yb = -ly + leg / 2, ly - leg / 2
        z_top = H - top
        b.horizontal_board(xb, xf, ya, yb, z_top - dh, t)                 # housing floor
        b.body.boxes.append(box(xb, xb + t, ya, yb, z_top - dh, z_top))   # housing back
        edges = np.linspace(ya, yb, drawers + 1)
        for k in range(drawers):
            b.drawer((edges[k], edges[k + 1], z_top - dh, z_top), xf, (xf - xb) * 0.85, rng, wall=0.01)
    return b.spec(), WOOD, {"depth": D, "width": W, "height": H, "drawers": drawers}


GENERATORS = {"cabinet": make_cabinet, "table": make_table}
