"""The affordance node's parameters: one table of specs, pure validation, rclpy descriptors.

Every parameter the node declares is a :class:`ParamSpec` in :data:`PARAMS`.  The table is
the single source of truth for the declared defaults, the descriptors (with integer /
floating-point ranges that rclpy enforces), ``--help`` text and the YAML in
``config/affordance_node.yaml`` (a test keeps them in step).  :func:`validate` holds the
checks rclpy's ranges cannot express (choices, array length, finite numbers); the node's
set-parameters callback calls it so a bad runtime change is rejected with a reason.

rclpy is imported only inside :func:`descriptor`, so this module works without ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from o2o_core.tasks import START_CLEARANCE, TASK_NAMES

#: The node's default name (parameter files may use it, or `/**`, as their top-level key).
NODE_NAME = "affordance_node"

TRIGGERS = ("topic", "service", "both")
DEVICES = ("auto", "cpu", "cuda")
DTYPES = ("fp32", "bf16")
RELIABILITIES = ("best_effort", "reliable")
NORMALS_FACING = ("sensor", "up")


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    Attributes:
        name: parameter name.
        default: declared default; its Python type fixes the ROS type
            (str, bool, int, float, list[float]).
        description: one line for the descriptor and ``--help``.
        choices: allowed values of a string parameter (empty: any string).
        int_range / float_range: inclusive (lo, hi) -> the descriptor's range.
        length: required length of a double-array parameter.
        read_only: cannot change after start (the descriptor says so).
    """

    name: str
    default: Any
    description: str
    choices: tuple[str, ...] = ()
    int_range: tuple[int, int] | None = None
    float_range: tuple[float, float] | None = None
    length: int | None = None
    read_only: bool = False
    constraints: str = field(default="")

    def constraint_text(self) -> str:
        """Human-readable constraint (descriptor ``additional_constraints``)."""
        if self.constraints:
            return self.constraints
        if self.choices:
            return "one of: " + ", ".join(self.choices)
        if self.int_range:
            return f"integer in [{self.int_range[0]}, {self.int_range[1]}]"
        if self.float_range:
            return f"number in [{self.float_range[0]:g}, {self.float_range[1]:g}]"
        if self.length:
            return f"{self.length} finite numbers"
        return ""


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("task", "placement", "Affordance task; switching loads that task's weights.",
              choices=TASK_NAMES),
    ParamSpec("weights", "", "Checkpoint path (.safetensors); empty = the shipped weights "
              "o2o_core/weights/<task>.safetensors.", constraints="empty or an existing checkpoint"),
    ParamSpec("device", "auto", "Inference device: auto picks cuda when available.", choices=DEVICES),
    ParamSpec("dtype", "fp32", "Inference precision; bf16 runs as fp32 (one warning, diagnostics "
              "key dtype_fallback) on a CPU without native bf16.", choices=DTYPES),
    ParamSpec("trigger", "both", "topic: predict on every scene_cloud; service: only the "
              "`predict` service; both.", choices=TRIGGERS),
    ParamSpec("num_seeds", 0, "Seed points scored per prediction (0 = the model's default).",
              int_range=(0, 100000)),
    ParamSpec("top_k", 5, "Pose suggestions published per result (a service request's "
              "top_k > 0 overrides it).", int_range=(1, 100)),
    ParamSpec("min_score", 0.0, "Drop suggestions scoring below this.", float_range=(0.0, 1.0)),
    ParamSpec("suggestion_min_distance", 0.05, "Minimum distance between suggested contact "
              "points, metres.", float_range=(0.0, 10.0)),
    ParamSpec("suggestion_smoothing", 0.0, "Radius (m) of heatmap smoothing before picking: seeds are "
              "ranked by the mean score of the scene points within it (0 = off: by their own score); "
              "published scores stay each point's own.", float_range=(0.0, 0.5)),
    ParamSpec("start_collision_check", True, "Never suggest a start pose whose acting-object box "
              "(shrunk by start_clearance) already holds scan points: such a start collides."),
    ParamSpec("start_clearance", START_CLEARANCE, "Metres the start-collision check shrinks the object's "
              "box by on every side (keeps its support and scan noise out).", float_range=(0.0, 0.1)),
    ParamSpec("yaw_samples", 1, "Object yaws tried per seed (1 = as held).", int_range=(1, 64)),
    ParamSpec("max_scene_points", 10000, "Above this many valid points the scene is "
              "down-sampled by farthest-point sampling; every input point still gets a value.",
              int_range=(64, 200000)),
    ParamSpec("max_input_points", 2000000, "Clouds with more points than this are rejected.",
              int_range=(1, 50000000)),
    ParamSpec("input_to_gravity", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "x y z roll pitch yaw "
              "(m, rad) of the input frame in a z-up frame, for clouds whose z is not up "
              "(a fixed transform; ignored when gravity_frame is set).", length=6),
    ParamSpec("gravity_frame", "", "A z-up TF frame (e.g. base_link, odom): when set, each cloud "
              "is transformed into it from its own frame_id at its stamp (TF), the acting "
              "object's cloud too, and input_to_gravity is ignored. Empty = the fixed "
              "input_to_gravity, the object cloud taken as oriented like the scene's frame."),
    ParamSpec("output_frame", "", "Frame of every output (affordance cloud, poses, markers), "
              "looked up in TF at the cloud's stamp; empty = the scene cloud's own frame."),
    ParamSpec("tf_timeout_s", 0.2, "Seconds to wait for a cloud's transforms to arrive before "
              "it is rejected (reason on /diagnostics).", float_range=(0.0, 10.0)),
    ParamSpec("tf_backend", "auto", "TF listener: tf2_ros (a full ROS install), builtin (follows "
              "/tf and /tf_static itself) or auto (tf2_ros when it imports).",
              choices=("auto", "tf2_ros", "builtin"), read_only=True),
    ParamSpec("normals_facing", "sensor", "Scene clouds without normal_x/y/z fields get PCA "
              "normals oriented towards the sensor (sensor_position) or upwards.",
              choices=NORMALS_FACING),
    ParamSpec("sensor_position", [0.0, 0.0, 0.0], "x y z (m) of the sensor in the input frame "
              "(the origin when clouds arrive in the camera's frame).", length=3),
    ParamSpec("object_mesh", "", "Mesh file of the acting object (.obj .stl .ply .glb .gltf "
              ".off); its surface is sampled once (area-weighted, seed 0, the model's object "
              "size in points) and used until an object_cloud arrives. Empty = none.",
              constraints="empty or a readable mesh file"),
    ParamSpec("object_mesh_scale", 1.0, "Scale of the mesh's vertices before posing "
              "(0.001 for a mesh in millimetres).", float_range=(1e-6, 1e6)),
    ParamSpec("object_mesh_frame", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "x y z roll pitch yaw "
              "(m, rad) of the mesh in the object frame (held as it will be used, oriented like "
              "the scene's input frame): a vertex v becomes R (scale v) + t.", length=6),
    ParamSpec("publish_markers", True, "Publish visualization_msgs/MarkerArray on `markers`."),
    ParamSpec("scene_reliability", "best_effort", "QoS reliability of the scene_cloud "
              "subscription (sensor-data QoS by default).", choices=RELIABILITIES),
    ParamSpec("warn_throttle_s", 2.0, "Minimum seconds between repeated warnings of one kind.",
              float_range=(0.0, 3600.0)),
    ParamSpec("diagnostics_period_s", 1.0, "Seconds between /diagnostics messages.",
              float_range=(0.1, 60.0), read_only=True),
)

PARAMS_BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in PARAMS}


def defaults() -> dict[str, Any]:
    """Name -> declared default of every parameter."""
    return {spec.name: spec.default for spec in PARAMS}


def validate(name: str, value: Any) -> str | None:
    """Why ``value`` is not acceptable for parameter ``name``; ``None`` when it is.

    Checks the type, choices, ranges, array length and finiteness (pure; no file access).
    """
    spec = PARAMS_BY_NAME.get(name)
    if spec is None:
        return f"unknown parameter {name!r}"
    kind = type(spec.default)
    if kind is bool:
        if not isinstance(value, bool):
            return f"{name} must be a bool, got {value!r}"
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return f"{name} must be an integer, got {value!r}"
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{name} must be a finite number, got {value!r}"
    elif kind is str:
        if not isinstance(value, str):
            return f"{name} must be a string, got {value!r}"
    elif kind is list:
        try:
            values = [float(v) for v in value]
        except (TypeError, ValueError):
            return f"{name} must be a list of numbers, got {value!r}"
        if spec.length is not None and len(values) != spec.length:
            return f"{name} needs {spec.length} numbers, got {len(values)}"
        if not all(math.isfinite(v) for v in values):
            return f"{name} must be finite, got {value!r}"
    if spec.choices and value not in spec.choices:
        return f"{name} must be one of {', '.join(spec.choices)}; got {value!r}"
    if spec.int_range and not spec.int_range[0] <= value <= spec.int_range[1]:
        return f"{name} must be in [{spec.int_range[0]}, {spec.int_range[1]}], got {value}"
    if spec.float_range and not spec.float_range[0] <= value <= spec.float_range[1]:
        return f"{name} must be in [{spec.float_range[0]:g}, {spec.float_range[1]:g}], got {value}"
    return None


def descriptor(spec: ParamSpec):
    """The rcl_interfaces ParameterDescriptor of ``spec`` (ranges, read-only, constraints)."""
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        ParameterType,
    )

    types = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
             list: ParameterType.PARAMETER_DOUBLE_ARRAY}
    desc = ParameterDescriptor(name=spec.name, type=types[type(spec.default)],
                               description=spec.description,
                               additional_constraints=spec.constraint_text(),
                               read_only=spec.read_only)
    if spec.int_range:
        desc.integer_range = [IntegerRange(from_value=spec.int_range[0],
                                           to_value=spec.int_range[1], step=1)]
    if spec.float_range:
        desc.floating_point_range = [FloatingPointRange(from_value=float(spec.float_range[0]),
                                                        to_value=float(spec.float_range[1]),
                                                        step=0.0)]
    return desc


def declare_all(node) -> dict[str, Any]:
    """Declare every parameter on ``node`` (overrides from --ros-args / YAML apply) -> values."""
    node.declare_parameters("", [(spec.name, spec.default, descriptor(spec)) for spec in PARAMS])
    return {spec.name: node.get_parameter(spec.name).value for spec in PARAMS}


def check_all(values: dict[str, Any]) -> list[str]:
    """Every validation problem in a full set of values (used at start-up)."""
    problems = []
    for name, value in values.items():
        reason = validate(name, value)
        if reason:
            problems.append(reason)
    return problems


def format_value(value: Any) -> str:
    """YAML-ish rendering of one value (``--help`` and ``--print-parameters``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(float(v)) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)
