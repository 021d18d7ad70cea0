# The full result of one affordance prediction: a per-point affordance cloud and the best
# start poses for the acting object, best first.

# stamp: copied from the scene cloud the prediction was made for; frame_id: the scene
# cloud's frame (z up), which every pose and point below is expressed in.
std_msgs/Header header

# Task the prediction is for: "placement", "fitting", "pushing" or "stacking".
string task

# The scored scene points: fields x, y, z (float32, metres, header frame) and affordance
# (float32, predicted success probability in [0, 1]; 0 where the task is not applicable,
# e.g. a point on a wall for placement).
sensor_msgs/PointCloud2 affordance_cloud

# Suggested start poses of the acting object, sorted by score, best first (may be empty
# when no point scores above the node's minimum score).
PoseSuggestion[] suggestions

# Wall time of the network forward pass and pose selection, milliseconds.
float32 inference_ms

# Identifier of the weights that produced this result (a digest of the checkpoint file),
# so that results can be traced to a model.
string model_id
