"""Build the node's output messages from a prediction (small pure functions).

All outputs carry the header they are given: the scene cloud's stamp and the node's output
frame (the scene cloud's own frame unless ``output_frame`` names another); every position is
in that frame (the :class:`o2o_afford_ros.pipeline.Suggestion` values already are).
"""

from __future__ import annotations

import numpy as np

from o2o_afford_ros.pipeline import Outcome, Suggestion
from o2o_afford_ros.pointcloud2 import create_cloud_with_fields


def copy_header(header):
    """A new std_msgs/Header with ``header``'s stamp and frame_id."""
    from std_msgs.msg import Header

    return Header(stamp=header.stamp, frame_id=header.frame_id)


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamped_header(stamp, frame_id: str):
    """A new std_msgs/Header with ``stamp`` and ``frame_id``."""
    from std_msgs.msg import Header

    return Header(stamp=stamp, frame_id=frame_id)


def affordance_cloud(header, xyz_input: np.ndarray, heat: np.ndarray):
    """PointCloud2 with float32 x, y, z, affordance: one point per valid input point [N]."""
    return create_cloud_with_fields(copy_header(header), xyz_input, {"affordance": heat})


def pose(position, orientation_xyzw):
    """geometry_msgs/Pose from position [3] and quaternion (x, y, z, w)."""
    from geometry_msgs.msg import Point, Pose, Quaternion

    x, y, z, w = (float(v) for v in orientation_xyzw)
    px, py, pz = (float(v) for v in position)
    return Pose(position=Point(x=px, y=py, z=pz), orientation=Quaternion(x=x, y=y, z=z, w=w))


def pose_array(header, suggestions: list[Suggestion]):
    """geometry_msgs/PoseArray of the suggested start poses, best first."""
    from geometry_msgs.msg import PoseArray

    return PoseArray(header=copy_header(header),
                     poses=[pose(s.position, s.orientation_xyzw) for s in suggestions])


def pose_suggestion(s: Suggestion):
    """o2o_afford_msgs/PoseSuggestion from one :class:`Suggestion`."""
    from geometry_msgs.msg import Point, Vector3

    from o2o_afford_msgs.msg import PoseSuggestion

    cx, cy, cz = (float(v) for v in s.contact_point)
    ax, ay, az = (float(v) for v in s.approach)
    return PoseSuggestion(pose=pose(s.position, s.orientation_xyzw),
                          contact_point=Point(x=cx, y=cy, z=cz), approach=Vector3(x=ax, y=ay, z=az),
                          score=float(s.score), point_index=int(s.point_index))


def affordance_result(header, task: str, cloud, outcome: Outcome, model_id: str):
    """o2o_afford_msgs/AffordanceResult (cloud: the already built affordance cloud)."""
    from o2o_afford_msgs.msg import AffordanceResult

    return AffordanceResult(header=copy_header(header), task=task, affordance_cloud=cloud,
                            suggestions=[pose_suggestion(s) for s in outcome.suggestions],
                            inference_ms=float(outcome.inference_ms), model_id=str(model_id))
