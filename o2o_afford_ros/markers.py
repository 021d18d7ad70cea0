"""visualization_msgs/MarkerArray for RViz: the top-k poses and the acting object's box.

Every array starts with a DELETEALL marker, so stale markers of an earlier result never
linger.  Per suggestion (rank r, best first): an ARROW from the object's start centre to the
contact point (namespace ``approach``), a TEXT with rank and score (``score``); for the
best suggestion also a CUBE of the acting object's box at its start pose (``object_box``).
Colours go from green (score 1) to red (score 0).
"""

from __future__ import annotations

import numpy as np

from o2o_afford_ros.messages import copy_header, pose
from o2o_afford_ros.pipeline import Suggestion


def _color(score: float, alpha: float = 0.9):
    from std_msgs.msg import ColorRGBA

    s = float(np.clip(score, 0.0, 1.0))
    return ColorRGBA(r=1.0 - s, g=s, b=0.1, a=alpha)


def _point(xyz):
    from geometry_msgs.msg import Point

    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def marker_array(header, suggestions: list[Suggestion], object_box_size: np.ndarray,
                 lifetime_s: float = 0.0):
    """MarkerArray: DELETEALL, then arrows + labels for ``suggestions`` and the best one's box.

    ``object_box_size`` [3]: the acting object's axis-aligned box (metres), as held.
    """
    from builtin_interfaces.msg import Duration
    from visualization_msgs.msg import Marker, MarkerArray

    head = copy_header(header)
    life = Duration(sec=int(lifetime_s), nanosec=int((lifetime_s % 1) * 1e9))
    markers = [Marker(header=head, action=Marker.DELETEALL)]
    size = np.maximum(np.asarray(object_box_size, dtype=np.float64), 1e-3)
    shaft = float(np.clip(size.min() * 0.1, 0.003, 0.02))
    for rank, s in enumerate(suggestions):
        markers.append(Marker(header=head, ns="approach", id=rank, type=Marker.ARROW,
                              action=Marker.ADD, points=[_point(s.position), _point(s.contact_point)],
                              color=_color(s.score), lifetime=life))
        markers[-1].scale.x, markers[-1].scale.y, markers[-1].scale.z = shaft, 2 * shaft, 2 * shaft
        markers[-1].pose.orientation.w = 1.0
        label = Marker(header=head, ns="score", id=rank, type=Marker.TEXT_VIEW_FACING,
                       action=Marker.ADD, text=f"#{rank + 1} {s.score:.2f}",
                       pose=pose(s.position + np.array([0, 0, size[2] / 2 + 0.02]), [0, 0, 0, 1]),
                       color=_color(s.score, 1.0), lifetime=life)
        label.scale.z = 0.03
        markers.append(label)
    if suggestions:
        best = suggestions[0]
        box = Marker(header=head, ns="object_box", id=0, type=Marker.CUBE, action=Marker.ADD,
                     pose=pose(best.position, best.orientation_xyzw),
                     color=_color(best.score, 0.35), lifetime=life)
        box.scale.x, box.scale.y, box.scale.z = (float(v) for v in size)
        markers.append(box)
    return MarkerArray(markers=markers)
