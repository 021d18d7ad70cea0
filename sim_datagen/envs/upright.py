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

from o2o_core.geometry.rotations import quat_wxyz_to_matrix

from .checks import rigid_component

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

    Each call costs a few microseconds (plain floats): it reads the pose and velocities,
    and bounds the rotational energy from above by the largest principal moment of inertia
    (a larger energy only makes the exit rarer).
    """

    def __init__(self, entity, vertices: np.ndarray, q0, min_up_cos: float,
                 penetration: float = 2e-3, margin: float = 3e-3):
        self.body = rigid_component(entity)
        self.min_up_cos = float(min_up_cos)
        cm_p = np.asarray(self.body.cmass_local_pose.p, dtype=np.float64)
        self._cm = [float(v) for v in cm_p]
        mass = float(self.body.mass)
        self._spin = float(np.max(self.body.inertia)) / mass       # I_max / m, m^2
        u = np.asarray(vertices, dtype=np.float64) - cm_p
        h0 = float(-u[:, 2].min())
        r = float(np.linalg.norm(u, axis=1).max())
        self._up0 = [float(v) for v in quat_wxyz_to_matrix(q0)[:, 2]]  # start body z axis, world
        start_tilt = math.acos(max(-1.0, min(1.0, self._up0[2])))
        alpha = math.acos(self.min_up_cos) + start_tilt
        #: least height (m) of the centre of mass of any upright pose, less the margin
        self.floor = h0 - 2.0 * r * math.sin(alpha / 2.0) - float(penetration) - float(margin)

    def height_equivalent(self, pose=None) -> float:
        """E / (m g) in metres, at most: centre-of-mass height plus kinetic energy as height."""
        pose = self.body.entity_pose if pose is None else pose
        w, x, y, z = pose.q.tolist()
        cx, cy, cz = self._cm
        z_com = pose.p.tolist()[2] + 2.0 * (x * z - w * y) * cx + 2.0 * (y * z + w * x) * cy \
            + (1.0 - 2.0 * (x * x + y * y)) * cz
        vx, vy, vz = self.body.linear_velocity.tolist()
        ax, ay, az = self.body.angular_velocity.tolist()
        kinetic = 0.5 * (vx * vx + vy * vy + vz * vz) + 0.5 * self._spin * (ax * ax + ay * ay + az * az)
        return z_com + kinetic / GRAVITY

    def cannot_return(self) -> bool:
        """True when the item is tilted past the tolerance and its energy keeps it there."""
        pose = self.body.entity_pose
        w, x, y, z = pose.q.tolist()
        ux, uy, uz = self._up0
        up_cos = ux * 2.0 * (x * z + w * y) + uy * 2.0 * (y * z - w * x) + uz * (1.0 - 2.0 * (x * x + y * y))
        # 1e-9 below the tolerance: pushing's judge (tilt_cos, numpy) then calls it toppled too
        if up_cos >= self.min_up_cos - 1e-9:
            return False
        return self.height_equivalent(pose) < self.floor
