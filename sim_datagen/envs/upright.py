"""An energy bound that decides "toppled for good" after the push (pushing's exact early exit).

Pushing labels an item ``toppled`` when its body z axis ends more than acos(``min_up_cos``)
(2.56 deg) off the axis it had at the start, whether or not it comes to rest: a rested item
is judged by its final pose, and an item still moving after ``max_steps`` but tilted is
toppled too (pushing.py).  After the push nothing does work on the item: the pusher stands
still (a kinematic body at rest), the ground is static, gravity is conservative, and
friction, damping and the 0.01 restitution only take energy away.  So its total energy

    E = m g z_com + 1/2 m |v|^2 + 1/2 w^T I w          (world frame, z up, ground at z = 0)

never grows, and an item whose E is below the least potential energy of any pose in the
"upright" cone can never get back into that cone: its label is ``toppled`` whatever
happens in the remaining steps.

The least potential energy of an upright pose.  Let u_v = v - c be the item's collision
vertices relative to its centre of mass (body frame), h0 = -min_v u_v,z the height of the
centre of mass above the lowest vertex with the body frame exactly upright, and
r = max_v |u_v|.  A rotation R whose body z axis is within ``alpha`` of world z is
T Rz(phi), with Rz(phi) a turn about world z (which leaves h0 as it is) and T a rotation
by at most ``alpha``, which moves every u_v by at most 2 r sin(alpha / 2).  So the centre
of mass of R stands at least ``h0 - 2 r sin(alpha / 2)`` above R's lowest point, and at
least that minus ``penetration`` above the ground (lower would put the item through it).
The upright cone around the start axis lies within ``alpha`` = acos(min_up_cos) + the
start axis' own tilt from world z.  Resting higher (on the pusher) only costs more.

The exit fires when ``E / (m g)`` is below that height by a further ``margin`` (the
solver's numerical energy errors: contact jitter of an item that never rests, far below
a millimetre) and the item is tilted past the tolerance now.  Lying bottles and cans
(centre of mass centimetres lower than standing) pass it at once; an item leaning or
rocking on an edge (centre of mass higher than standing) never does, and runs the full
rest rule.
"""

from __future__ import annotations

import math

import numpy as np

from .checks import quat_to_matrix, rigid_component, tilt_cos

GRAVITY = 9.81


class UprightBound:
    """``cannot_return()`` is True once the item's energy rules out every upright pose.

    Args:
        entity: the scene object (a dynamic rigid body).
        vertices: [v, 3] its collision vertices in its own (entity) frame, scaled.
        q0: [4] wxyz orientation at the start of the trial (the reference for the tilt).
        min_up_cos: the upright tolerance (cos of the largest tilt still upright).
        penetration: metres an item may sink into the ground.
        margin: metres of height kept for the solver's energy errors.
    """

    def __init__(self, entity, vertices: np.ndarray, q0, min_up_cos: float,
                 penetration: float = 2e-3, margin: float = 3e-3):
        self.body = rigid_component(entity)
        self.q0 = np.asarray(q0, dtype=np.float64)
        self.min_up_cos = float(min_up_cos)
        cm = self.body.cmass_local_pose
        self._cm_p = np.asarray(cm.p, dtype=np.float64)
        self._cm_r = quat_to_matrix(cm.q)
        self._inertia = np.asarray(self.body.inertia, dtype=np.float64)     # principal, cmass frame
        self._mass = float(self.body.mass)
        u = np.asarray(vertices, dtype=np.float64) - self._cm_p
        h0 = float(-u[:, 2].min())
        r = float(np.linalg.norm(u, axis=1).max())
        start_tilt = math.acos(max(-1.0, min(1.0, float(quat_to_matrix(self.q0)[2, 2]))))
        alpha = math.acos(self.min_up_cos) + start_tilt
        #: least height (m) of the centre of mass of any upright pose, less the margin
        self.floor = h0 - 2.0 * r * math.sin(alpha / 2.0) - float(penetration) - float(margin)

    def height_equivalent(self) -> float:
        """E / (m g) in metres: centre-of-mass height plus kinetic energy as height."""
        pose = self.body.entity_pose
        rot = quat_to_matrix(pose.q)
        z_com = float(pose.p[2]) + float(rot[2] @ self._cm_p)
        v = np.asarray(self.body.linear_velocity, dtype=np.float64)
        w = (rot @ self._cm_r).T @ np.asarray(self.body.angular_velocity, dtype=np.float64)
        kinetic = 0.5 * self._mass * float(v @ v) + 0.5 * float(self._inertia @ (w * w))
        return z_com + kinetic / (self._mass * GRAVITY)

    def cannot_return(self) -> bool:
        """True when the item is tilted past the tolerance and its energy keeps it there."""
        if tilt_cos(self.q0, self.body.entity_pose.q) >= self.min_up_cos:
            return False
        return self.height_equivalent() < self.floor
