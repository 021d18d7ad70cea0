"""Task specifications shared by data generation, training, inference and the node.

Frame: **cambase** (docs/architecture.md, "Frames and units"): z is world up, x is the camera's forward direction
projected on the horizontal plane, y = z × x.  Units: metres.

For every task T the paper defines a start offset r_T(O) between the interaction point p
on the scene and the centre c of the acting object O at the start of the interaction:
``c = p + r_T(O)``.  The centre is the centre of O's axis-aligned bounding box in
cambase, and s = (s_x, s_y, s_z) is that box's size.  Every offset here is linear in s:
``r_T(O) = offset_scale * s + offset_bias`` (elementwise), so the same two constants work
on numpy arrays and torch tensors of shape ``[..., 3]`` alike.

Masks (per scan point, paper sec. 4 and the reference code):

==========  ==========================================  ===========================================
task        applicable                                  possible
==========  ==========================================  ===========================================
placement   every point                                 up-facing: normal_z > 0.95
fitting     below the heavy object's top minus 5 cm     applicable and up-facing
pushing     every point                                 every point
stacking    ground points                               ground points
==========  ==========================================  ===========================================

"Possible" points are where a positive can occur at all; training draws augmented
negatives from applicable-but-not-possible points (placement, fitting).  At inference,
points that are not applicable get affordance 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from o2o_core.geometry.boxes import box_center_and_size

#: A scan point is "up-facing" when its unit normal's z component exceeds this.
UP_NORMAL_Z = 0.95
#: Fitting: points within this distance below the heavy object's top belong to placement.
FITTING_TOP_MARGIN = 0.05
#: Ground estimate at inference: points within this height above the lowest points.
GROUND_TOLERANCE = 0.01
#: Default clearance (metres) of the suggestions' start-collision check: the acting object's
#: start box is shrunk by it on every side before scan points inside it count
#: (o2o_core.inference.poses.make_suggestions).
START_CLEARANCE = 0.005


@dataclass(frozen=True)
class TaskSpec:
    """One task's geometry.

    Attributes:
        name: ``placement`` | ``fitting`` | ``pushing`` | ``stacking``.
        offset_scale: [3] multiplies the acting object's box size s (cambase).
        offset_bias: [3] metres added after scaling.
        motion: [3] unit direction the acting object is moved in during the trial
            (cambase): gravity drop ``(0, 0, -1)``, a push along +x, or zero (stacking:
            the acting object stays; the scene object is dropped on it).
        front_face_contact: True when the object's front face (not its bottom) meets p.
    """

    name: str
    offset_scale: tuple[float, float, float]
    offset_bias: tuple[float, float, float]
    motion: tuple[float, float, float]
    front_face_contact: bool = False

    def start_offset(self, size):
        """r_T(O) for box size ``size`` [..., 3] (numpy or torch) -> [..., 3], cambase."""
        if isinstance(size, np.ndarray):
            scale = np.asarray(self.offset_scale, dtype=size.dtype)
            bias = np.asarray(self.offset_bias, dtype=size.dtype)
        else:  # torch tensor; imported lazily so this module stays torch-free
            scale = size.new_tensor(self.offset_scale)
            bias = size.new_tensor(self.offset_bias)
        return size * scale + bias

    @property
    def approach(self) -> tuple[float, float, float]:
        """Unit direction [3] (cambase) the acting object moves in to and from its start pose:
        ``motion``, or straight down where the object does not move (stacking)."""
        return self.motion if any(self.motion) else (0.0, 0.0, -1.0)

    def start_center(self, point, size):
        """Acting object's box centre at the start: p + r_T(O); [..., 3] cambase."""
        return point + self.start_offset(size)


TASKS: dict[str, TaskSpec] = {
    "placement": TaskSpec("placement", (0.0, 0.0, 0.5), (0.0, 0.0, 0.01), (0.0, 0.0, -1.0)),
    "fitting": TaskSpec("fitting", (0.0, 0.0, 0.5), (0.0, 0.0, 0.01), (0.0, 0.0, -1.0)),
    "pushing": TaskSpec("pushing", (-0.5, 0.0, 0.5), (-0.1, 0.0, 0.02), (1.0, 0.0, 0.0),
                        front_face_contact=True),
    "stacking": TaskSpec("stacking", (0.0, 0.0, 0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
}
TASK_NAMES: tuple[str, ...] = tuple(TASKS)


def get_task(name: str) -> TaskSpec:
    """The :class:`TaskSpec` called ``name``; ``ValueError`` naming the valid ones otherwise."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; expected one of {', '.join(TASK_NAMES)}") from None


def place_object(task: str, object_xyz: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Move the acting cloud ``object_xyz`` [m, 3] to its start pose at scene point ``point`` [3].

    The cloud keeps its orientation; its box centre goes to p + r_T(O).  Returns [m, 3].
    """
    center, size = box_center_and_size(object_xyz)
    return object_xyz - center + get_task(task).start_center(np.asarray(point, object_xyz.dtype), size)


def up_facing(normals: np.ndarray) -> np.ndarray:
    """[n, 3] unit normals (cambase) -> [n] bool, normal_z > :data:`UP_NORMAL_Z`."""
    return np.asarray(normals)[:, 2] > UP_NORMAL_Z


def task_masks(task: str, xyz: np.ndarray, normals: np.ndarray | None = None,
               ground: np.ndarray | None = None,
               heavy_top_z: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Applicable and possible masks of one scan.

    Args:
        task: task name.
        xyz: [n, 3] scan points, cambase.
        normals: [n, 3] unit normals, cambase; needed by placement and fitting.
        ground: [n] bool, points on the ground; needed by stacking.  ``None`` estimates it
            (inference; :func:`estimate_ground`).
        heavy_top_z: fitting only, the z of the heavy object's top; ``None`` takes the
            highest scan point (inference, where the scene is the heavy object).

    Returns:
        (applicable [n] bool, possible [n] bool).
    """
    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must have shape [n, 3], got {xyz.shape}")
    n = xyz.shape[0]
    everything = np.ones(n, dtype=bool)
    name = get_task(task).name
    if name in ("placement", "fitting"):
        if normals is None:
            raise ValueError(f"task {name} needs normals to compute its masks")
        up = up_facing(normals)
        if name == "placement":
            return everything, up
        top = float(xyz[:, 2].max()) if heavy_top_z is None else float(heavy_top_z)
        applicable = xyz[:, 2] < top - FITTING_TOP_MARGIN
        return applicable, applicable & up
    if name == "pushing":
        return everything, everything.copy()
    if ground is None:
        ground = estimate_ground(xyz, normals) if n else everything
    ground = np.asarray(ground, dtype=bool)
    return ground, ground.copy()


def estimate_ground(xyz: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
    """[n] bool: the scan points on the ground (stacking at inference, without labels).

    The ground is the lowest *up-facing* surface: its level is the 2nd percentile of the
    up-facing points' z (robust to the few points below it, e.g. on the sides of a ground
    slab or from depth noise), and the points within :data:`GROUND_TOLERANCE` of that level
    that face up are the ground.  Without normals (or with fewer than 3 up-facing points)
    every point counts as up-facing.  A "lowest point + tolerance" rule picked the ground
    slab's side faces instead of its top in our simulated scans.
    """
    xyz = np.asarray(xyz)
    z = xyz[:, 2]
    up = up_facing(normals) if normals is not None else np.ones(len(z), dtype=bool)
    if up.sum() < 3:
        up = np.ones(len(z), dtype=bool)
    level = float(np.percentile(z[up], 2, method="lower"))
    return up & (np.abs(z - level) <= GROUND_TOLERANCE)
