# Parameters of the O2O-Afford perception node (o2o_afford_ros/params.py declares them,
# with descriptors and ranges; tests/ros/test_node_parts.py keeps this file in step).
# Use: ros2 run o2o_afford_ros affordance_node --ros-args --params-file <this file>
#  or: ros2 launch o2o_afford_ros affordance.launch.py params_file:=<this file>
# Keyed /** (every node name, every namespace), so a renamed or namespaced node reads it.
/**:
  ros__parameters:
    # Affordance task; switching loads that task's weights. [one of: placement, fitting, pushing, stacking]
    task: "placement"
    # Checkpoint path (.safetensors); empty = the shipped weights o2o_core/weights/<task>.safetensors. [empty or an existing checkpoint]
    weights: ""
    # Inference device: auto picks cuda when available. [one of: auto, cpu, cuda]
    device: "auto"
    # Inference precision. [one of: fp32, bf16]
    dtype: "fp32"
    # topic: predict on every scene_cloud; service: only the `predict` service; both. [one of: topic, service, both]
    trigger: "both"
    # Seed points scored per prediction (0 = the model's default). [integer in [0, 100000]]
    num_seeds: 0
    # Pose suggestions published per result (a service request's top_k > 0 overrides it). [integer in [1, 100]]
    top_k: 5
    # Drop suggestions scoring below this. [number in [0, 1]]
    min_score: 0.0
    # Minimum distance between suggested contact points, metres. [number in [0, 10]]
    suggestion_min_distance: 0.05
    # Radius (m) of heatmap smoothing before picking: seeds are ranked by the mean score of the scene points within it (0 = off: by their own score); published scores stay each point's own. [number in [0, 0.5]]
    suggestion_smoothing: 0.0
    # Never suggest a start pose whose acting-object box (shrunk by start_clearance) already holds scan points: such a start collides.
    start_collision_check: true
    # Metres the start-collision check shrinks the object's box by on every side (keeps its support and scan noise out). [number in [0, 0.1]]
    start_clearance: 0.005
    # Object yaws tried per seed (1 = as held). [integer in [1, 64]]
    yaw_samples: 1
    # Above this many valid points the scene is down-sampled by farthest-point sampling; every input point still gets a value. [integer in [64, 200000]]
    max_scene_points: 10000
    # Clouds with more points than this are rejected. [integer in [1, 50000000]]
    max_input_points: 2000000
    # x y z roll pitch yaw (m, rad) of the input frame in a z-up frame, for clouds whose z is not up (a fixed transform; ignored when gravity_frame is set). [6 finite numbers]
    input_to_gravity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # A z-up TF frame (e.g. base_link, odom): when set, each cloud is transformed into it from its own frame_id at its stamp (TF), the acting object's cloud too, and input_to_gravity is ignored. Empty = the fixed input_to_gravity, the object cloud taken as oriented like the scene's frame.
    gravity_frame: ""
    # Frame of every output (affordance cloud, poses, markers), looked up in TF at the cloud's stamp; empty = the scene cloud's own frame.
    output_frame: ""
    # Seconds to wait for a cloud's transforms to arrive before it is rejected (reason on /diagnostics). [number in [0, 10]]
    tf_timeout_s: 0.2
    # TF listener: tf2_ros (a full ROS install), builtin (follows /tf and /tf_static itself) or auto (tf2_ros when it imports). [one of: auto, tf2_ros, builtin, read-only]
    tf_backend: "auto"
    # Scene clouds without normal_x/y/z fields get PCA normals oriented towards the sensor (sensor_position) or upwards. [one of: sensor, up]
    normals_facing: "sensor"
    # x y z (m) of the sensor in the input frame (the origin when clouds arrive in the camera's frame). [3 finite numbers]
    sensor_position: [0.0, 0.0, 0.0]
    # Mesh file of the acting object (.obj .stl .ply .glb .gltf .off); its surface is sampled once (area-weighted, seed 0, the model's object size in points) and used until an object_cloud arrives. Empty = none. [empty or a readable mesh file]
    object_mesh: ""
    # Scale of the mesh's vertices before posing (0.001 for a mesh in millimetres). [number in [1e-06, 1e+06]]
    object_mesh_scale: 1.0
    # x y z roll pitch yaw (m, rad) of the mesh in the object frame (held as it will be used, oriented like the scene's input frame): a vertex v becomes R (scale v) + t. [6 finite numbers]
    object_mesh_frame: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Publish visualization_msgs/MarkerArray on `markers`.
    publish_markers: true
    # QoS reliability of the scene_cloud subscription (sensor-data QoS by default). [one of: best_effort, reliable]
    scene_reliability: "best_effort"
    # Minimum seconds between repeated warnings of one kind. [number in [0, 3600]]
    warn_throttle_s: 2.0
    # Seconds between /diagnostics messages. [number in [0.1, 60]]
    diagnostics_period_s: 1.0
