"""Building blocks of the articulated generators: carcass, drawers, doors, shelves.

Frames (see :mod:`articulated_spec`): body frame z up, front face towards +x, footprint
centred on x = y = 0.  An *opening* is a rectangle in the front plane given as
``(y0, y1, z0, z1)`` (body frame); drawers and doors fill it.

Drawer link frame: origin at (front plane x, opening centre y, opening bottom z0); the
drawer moves along +x (prismatic, 0 = closed).  Door link frame: origin at the hinge
line's bottom end on the front plane; the door turns about +z (hinge on the +y side) or
-z (hinge on the -y side), 0 = closed, positive = open outwards.
"""

from __future__ import annotations

import numpy as np

from .articulated_spec import ArticulatedSpec, BoxShape, JointSpec, LinkSpec, UpSurface

OPEN_CLEARANCE = 10.0          # "clearance" of a surface with nothing above it (metres)


def box(x0, x1, y0, y1, z0, z1) -> BoxShape:
    """Box from its min/max corners (any order)."""
    lo = np.minimum([x0, y0, z0], [x1, y1, z1])
    hi = np.maximum([x0, y0, z0], [x1, y1, z1])
    return BoxShape(tuple(float(v) for v in (lo + hi) / 2), tuple(float(v) for v in hi - lo))


class ArticulatedBuilder:
    """Collects links and joints; ``body`` is the root link."""

    def __init__(self):
        self.body = LinkSpec("body", "body", [])
        self.links: list[LinkSpec] = [self.body]
        self.joints: list[JointSpec] = []
        self._count: dict[str, int] = {}

    def _name(self, role: str) -> str:
        k = self._count.get(role, 0)
        self._count[role] = k + 1
        return f"{role}_{k}"

    def spec(self) -> ArticulatedSpec:
        return ArticulatedSpec(self.links, self.joints)

    # -------------------------------------------------------------- body parts
    def carcass(self, depth: float, width: float, height: float, wall: float, base: float = 0.0,
                back: float | None = None):
        """Open-front box: sides, top, bottom (on a plinth of height ``base``) and back.

        The front (+x) stays open for drawers and doors; ``back`` is the back panel's
        thickness (default ``wall``).  Returns the inner box (x0, x1, y0, y1, z0, z1) in
        the body frame.
        """
        D, W, H, t = depth, width, height, wall
        b = t if back is None else back
        x0, x1 = -D / 2, D / 2
        self.body.boxes += [
            box(x0, x1, W / 2 - t, W / 2, 0, H),                   # +y side
            box(x0, x1, -W / 2, -W / 2 + t, 0, H),                 # -y side
            box(x0, x1, -W / 2 + t, W / 2 - t, H - t, H),          # top
            box(x0, x1, -W / 2 + t, W / 2 - t, base, base + t),    # bottom
            box(x0, x0 + b, -W / 2 + t, W / 2 - t, base + t, H - t),  # back
        ]
        if base > 0:
            self.body.boxes.append(box(x1 - 0.03, x1 - 0.01, -W / 2 + t, W / 2 - t, 0, base))
        self.body.up_surfaces.append(UpSurface(H, (x0, -W / 2), (x1, W / 2), OPEN_CLEARANCE))
        return (x0 + b, x1, -W / 2 + t, W / 2 - t, base + t, H - t)

    def horizontal_board(self, x0, x1, y0, y1, z, thickness):
        """A divider board in the body with its top at ``z``."""
        self.body.boxes.append(box(x0, x1, y0, y1, z - thickness, z))

    def vertical_board(self, x0, x1, y, z0, z1, thickness):
        self.body.boxes.append(box(x0, x1, y - thickness / 2, y + thickness / 2, z0, z1))

    def floor_surface(self, x0, x1, y0, y1, z, clearance):
        """Record an up-facing free floor of the body (inside a door compartment)."""
        self.body.up_surfaces.append(UpSurface(float(z), (float(x0), float(y0)), (float(x1), float(y1)),
                                               float(clearance)))

    # -------------------------------------------------------------- movable parts
    def drawer(self, opening, front_x: float, depth: float, rng: np.random.Generator,
               wall: float = 0.012, gap: float = 0.004, front: float = 0.018,
               handle: bool = True) -> LinkSpec:
        """A drawer filling ``opening``; inner box ``depth`` deep; prismatic along +x."""
        y0, y1, z0, z1 = opening
        w, h = y1 - y0, z1 - z0
        name = self._name("drawer")
        side_h = h - 2 * gap - rng.uniform(0.15, 0.35) * (h - 2 * gap)
        side_h = max(side_h, min(0.04, h - 2 * gap))
        iw = w - 2 * gap
        xb = -front - depth
        boxes = [
            box(-front, 0, -w / 2 + gap, w / 2 - gap, gap, h - gap),            # front panel
            box(xb, -front, -iw / 2, iw / 2, gap, gap + wall),                   # bottom
            box(xb, -front, iw / 2 - wall, iw / 2, gap + wall, gap + side_h),    # sides
            box(xb, -front, -iw / 2, -iw / 2 + wall, gap + wall, gap + side_h),
            box(xb, xb + wall, -iw / 2 + wall, iw / 2 - wall, gap + wall, gap + side_h),  # back
        ]
        if handle:
            hw = min(0.12, 0.5 * w)
            zc = h * 0.6
            boxes.append(box(0, 0.025, -hw / 2, hw / 2, zc - 0.008, zc + 0.008))
        surface = UpSurface(gap + wall, (xb + wall, -iw / 2 + wall), (-front, iw / 2 - wall),
                            h - gap - wall)
        link = LinkSpec(name, "drawer", boxes, up_surfaces=[surface])
        self.links.append(link)
        self.joints.append(JointSpec(f"{name}_joint", "prismatic", "body", name,
                                     (float(front_x), float((y0 + y1) / 2), float(z0)), (1.0, 0.0, 0.0),
                                     (0.0, float(0.85 * depth))))
        return link

    def door(self, opening, front_x: float, hinge_plus_y: bool, rng: np.random.Generator,
             thickness: float = 0.02, gap: float = 0.003, max_angle: float | None = None,
             handle: bool = True, role: str = "door", boxes_extra=None) -> LinkSpec:
        """A door covering ``opening`` in front of the front plane, hinged at one side."""
        y0, y1, z0, z1 = opening
        w, h = y1 - y0, z1 - z0
        name = self._name(role)
        sign = -1.0 if hinge_plus_y else 1.0           # the door extends from the hinge this way
        ya, yb = sorted((0.0, sign * (w - gap)))
        boxes = [box(0, thickness, ya, yb, gap, h - gap)]
        if handle:
            yh = sign * (w - 0.05)
            boxes.append(box(thickness, thickness + 0.025, yh - 0.008, yh + 0.008, h * 0.4, h * 0.6))
        boxes += list(boxes_extra or [])
        link = LinkSpec(name, "door", boxes)
        self.links.append(link)
        hinge_y = y1 if hinge_plus_y else y0
        axis = (0.0, 0.0, 1.0) if hinge_plus_y else (0.0, 0.0, -1.0)
        hi = float(max_angle if max_angle is not None else rng.uniform(1.4, 2.0))
        self.joints.append(JointSpec(f"{name}_joint", "revolute", "body", name,
                                     (float(front_x), float(hinge_y), float(z0)), axis, (0.0, hi)))
        return link

    def shelf(self, x0, x1, y0, y1, z_top, thickness, clearance) -> LinkSpec:
        """A shelf board (own link, fixed joint) with its top at ``z_top`` (body frame)."""
        name = self._name("shelf")
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        board = box(x0 - cx, x1 - cx, y0 - cy, y1 - cy, -thickness, 0)
        surface = UpSurface(0.0, (x0 - cx, y0 - cy), (x1 - cx, y1 - cy), float(clearance))
        link = LinkSpec(name, "shelf", [board], up_surfaces=[surface])
        self.links.append(link)
        self.joints.append(JointSpec(f"{name}_joint", "fixed", "body", name,
                                     (float(cx), float(cy), float(z_top))))
        return link


def split_heights(rng: np.random.Generator, total: float, count: int, minimum: float) -> list[float]:
    """``count`` random heights >= ``minimum`` summing to ``total``."""
    spare = total - count * minimum
    if spare < 0:
        raise ValueError("not enough height for the requested rows")
    w = rng.dirichlet(np.full(count, 2.0))
    return [float(minimum + spare * x) for x in w]
