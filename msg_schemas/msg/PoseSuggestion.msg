# One suggested start pose for the acting object, produced by the affordance node.
#
# Frame: the frame_id of the enclosing AffordanceResult's header (the node's output frame:
# the scene cloud's own frame unless the output_frame parameter names another). Units:
# metres, unit quaternions.

# The acting object's bounding-box centre and orientation at the START of the interaction:
# position = contact point p + the task offset r_T(O) (e.g. placement: the object hovers just
# above p; pushing: it stands beside p, facing the push direction); orientation = a rotation
# about z (the chosen yaw) applied to the object cloud as it was given to the node.
geometry_msgs/Pose pose

# Unit vector (same frame): the direction the acting object moves in when it goes to `pose`:
# down along gravity for placement, fitting and stacking, the push direction for pushing.
# A pre-pose for a planner: pose.position - d * approach (d: a clearance such as 0.1 m).
geometry_msgs/Vector3 approach

# The scene point p (metres, same frame) where the acting object interacts with the scene.
geometry_msgs/Point contact_point

# Predicted probability that the interaction succeeds, in [0, 1] (higher is better).
float32 score

# Index of contact_point among the scored scene points: its row in the result's
# affordance_cloud.
uint32 point_index
