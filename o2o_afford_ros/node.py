"""The rclpy affordance node: wiring only (topics, service, parameters, worker, diagnostics).

Names (all relative, so they remap): sub ``scene_cloud``, ``object_cloud``; pub
``affordance_cloud``, ``best_poses``, ``result``, ``markers``, ``/diagnostics``; srv
``predict``.  Decoding, geometry and message building live in pure modules
(inputs, pipeline, messages, markers, diagnostics); this file only connects them.

The acting object is the latest ``object_cloud`` message or, while none has arrived (or
after the parameter was set), the surface samples of the ``object_mesh`` parameter's file
(o2o_core.io.mesh; both go through inputs.orient_object, so equal points give equal results).

Threads: the executor's callbacks never run the network for topics.  A scene cloud goes
into a :class:`LatestSlot` (a newer cloud replaces a waiting one; replaced ones are counted
as dropped) and one worker thread predicts and publishes.  The node is spun by one
single-threaded executor (node_main.spin_node says why); the ``predict`` service runs
there and shares the model with the worker under a lock.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.service import Service
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from o2o_afford_msgs.msg import AffordanceResult
from o2o_afford_msgs.srv import PredictAffordance
from o2o_afford_ros import geometry, markers, messages
from o2o_afford_ros.diagnostics import NodeStats, diagnostic_array, score_calibration
from o2o_afford_ros.inputs import InputError, decode_object_points, decode_scene, orient_object
from o2o_afford_ros.latest import LatestSlot
from o2o_afford_ros.params import NODE_NAME, check_all, declare_all, validate
from o2o_afford_ros.pipeline import PredictSettings, predict_scene, settings_from_values
from o2o_afford_ros.predictor_cache import PredictorCache
from o2o_afford_ros.tf_buffer import TransformError

#: Parameters whose change needs another predictor.
MODEL_PARAMS = ("task", "weights", "device", "dtype")
#: Parameters that define the acting object's mesh (``object_mesh``).
MESH_PARAMS = ("object_mesh", "object_mesh_scale", "object_mesh_frame")
#: Parameters that need TF (a listener runs while one of them is set).
TF_PARAMS = ("gravity_frame", "output_frame")
#: Double-array parameters (rclpy hands them over as array.array).
ARRAY_PARAMS = ("input_to_gravity", "sensor_position", "object_mesh_frame")


class NodeStartError(RuntimeError):
    """The node cannot start (bad parameters, weights missing); the message says why."""


class AffordanceBase:
    """Everything the plain and the managed node share; mixed in before an rclpy node class.

    The parts, in the order a node goes through them (the plain node runs all three in
    its constructor; the lifecycle node maps them to transitions):

    - :meth:`_init_shared` (construction): parameters, statistics, parameter callbacks;
    - :meth:`load_model` (configure): check every parameter, load the predictor;
      :meth:`unload_model` (cleanup) frees it;
    - :meth:`start_io` (activate): publishers, subscriptions, the ``predict`` service and
      the worker thread; :meth:`stop_io` (deactivate) destroys them, keeping the model.

    ``/diagnostics`` runs from :meth:`start_diagnostics` on (the lifecycle node starts it
    at construction, so an unconfigured node still reports why it has no model).
    """

    def _init_shared(self) -> None:
        self._values = declare_all(self)
        for name in ARRAY_PARAMS:
            self._values[name] = list(self._values[name])
        self._stats = NodeStats()
        self._predictors = PredictorCache()
        self._model_lock = threading.Lock()
        self._last_warn: dict[str, float] = {}
        self._object = None  # (decoded [m, 3] points in the cloud's own frame, source msg)
        self._mesh = None  # MeshSurface of object_mesh, or None
        self._mesh_cloud = None  # [m, 3] f32 its surface samples (object frame), m = model's n_object
        self._mesh_sampled = None  # the MeshSurface that _mesh_cloud was sampled from
        self._pending_mesh = None  # (MeshSurface | None,) checked by the set-parameters callback
        self._pending_predictor = None
        self._predictor = None
        self._model_error = ""
        self._to_gravity = None
        self._io: list = []  # publishers, subscriptions, service while running
        self._scene_sub = None
        self._slot = None
        self._worker = None
        self._diag_timer = None
        self._tf = None  # the TF lookup (tf_listener.make_transforms) while a TF_PARAMS is set
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

    # ----------------------------------------------------------------- model
    def load_model(self) -> None:
        """Check every parameter and load the predictor; NodeStartError says what is wrong."""
        problems = check_all(self._values)
        if problems:
            self._model_error = "; ".join(problems)
            raise NodeStartError(self._model_error)
        try:
            mesh = self._open_mesh(self._values)
        except ValueError as exc:
            self._model_error = str(exc)
            raise NodeStartError(self._model_error) from None
        try:
            predictor = self._load_predictor(self._values)
        except (ValueError, FileNotFoundError, OSError) as exc:
            self._model_error = f"cannot load the model: {exc}"
            raise NodeStartError(self._model_error) from None
        self._predictor, self._model_error = predictor, ""
        self._to_gravity = geometry.transform_from_xyz_rpy(self._values["input_to_gravity"])
        self._mesh = mesh
        self._sample_mesh()

    def unload_model(self) -> None:
        """Drop the predictor, the cached ones and the acting object (frees their memory)."""
        with self._model_lock:
            self._predictor = self._pending_predictor = None
            self._predictors.clear()
            self._object = self._mesh = self._mesh_cloud = None

    @property
    def model_loaded(self) -> bool:
        return self._predictor is not None

    # ----------------------------------------------------------------- topics, service, worker
    def start_io(self) -> None:
        """Create the publishers, subscriptions and service, and start the worker thread."""
        reliable = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
        self._pub_cloud = self.create_publisher(PointCloud2, "affordance_cloud", reliable)
        self._pub_poses = self.create_publisher(PoseArray, "best_poses", reliable)
        self._pub_result = self.create_publisher(AffordanceResult, "result", reliable)
        self._pub_markers = self.create_publisher(MarkerArray, "markers", reliable)
        self._scene_sub = self._subscribe_scene()
        # The object cloud: a transient-local reliable reader gets a cloud latched before
        # the node started; a volatile best-effort reader matches any other publisher.
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        any_pub = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                             history=HistoryPolicy.KEEP_LAST)
        self._object_subs = [self.create_subscription(PointCloud2, "object_cloud",
                                                      self._on_object, qos) for qos in (latched, any_pub)]
        self._srv = self.create_service(PredictAffordance, "predict", self._on_service)
        self._start_tf()
        self._io = [self._pub_cloud, self._pub_poses, self._pub_result, self._pub_markers,
                    *self._object_subs, self._srv]
        self._slot = LatestSlot()
        self._worker = threading.Thread(target=self._work, args=(self._slot,),
                                        name="affordance_worker", daemon=True)
        self._worker.start()

    def stop_io(self) -> None:
        """Stop the worker (after its current prediction) and destroy the topics and service."""
        if self._slot is not None:
            self._slot.close()
        if self._worker is not None and self._worker.is_alive():
            self._worker.join(timeout=10.0)
        self._slot = self._worker = None
        for entity in [*self._io, *([self._scene_sub] if self._scene_sub is not None else [])]:
            if isinstance(entity, Publisher):
                self.destroy_publisher(entity)
            elif isinstance(entity, Service):
                self.destroy_service(entity)
            else:
                self.destroy_subscription(entity)
        self._io, self._scene_sub = [], None
        if self._tf is not None:
            self._tf.close()
            self._tf = None

    def _start_tf(self) -> None:
        """Start the TF listener when gravity_frame or output_frame is set (and none runs)."""
        if self._tf is not None or not any(self._values[k] for k in TF_PARAMS):
            return
        from o2o_afford_ros.tf_listener import make_transforms

        try:
            self._tf = make_transforms(self, self._values["tf_backend"])
        except ImportError as exc:
            raise NodeStartError(f"gravity_frame / output_frame need TF, but {exc} (the pip-only "
                                 "route builds tf2_msgs in `make setup`)") from None

    def start_diagnostics(self) -> None:
        """Publish /diagnostics every ``diagnostics_period_s`` from now on."""
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._diag_timer = self.create_timer(self._values["diagnostics_period_s"], self._publish_diagnostics)

    # ----------------------------------------------------------------- set-up helpers
    def _load_predictor(self, values: dict):
        predictor = self._predictors.get(values["task"], values["weights"], values["device"], values["dtype"])
        if predictor.dtype_warning and predictor is not self._predictor:
            self.get_logger().warning(f"[dtype_fallback] {predictor.dtype_warning}")
        return predictor

    def _open_mesh(self, values: dict):
        """The MeshSurface that ``values`` describe (None for an empty ``object_mesh``).

        Reuses the current one when nothing changed; ValueError says why a mesh cannot be used.
        """
        if not values["object_mesh"]:
            return None
        from o2o_core.io.mesh import MeshSurface

        current = self._mesh
        try:
            mesh = MeshSurface(values["object_mesh"], values["object_mesh_scale"],
                               values["object_mesh_frame"])
        except (ValueError, OSError) as exc:
            raise ValueError(f"cannot load object_mesh: {exc}") from None
        return current if current is not None and current.key == mesh.key else mesh

    def _sample_mesh(self) -> None:
        """(Re)sample the mesh's surface for the loaded model: m = its preset's object size."""
        mesh, predictor = self._mesh, self._predictor
        if mesh is None or predictor is None:
            self._mesh_cloud = None
            return
        count = int(predictor.model.preset.n_object)
        cloud = self._mesh_cloud
        if cloud is None or len(cloud) != count or self._mesh_sampled is not mesh:
            self._mesh_cloud, self._mesh_sampled = mesh.cloud(count), mesh
            size = " x ".join(f"{v:.3f}" for v in mesh.size)
            self.get_logger().info(f"acting object: object_mesh {mesh.path} ({count} surface "
                                   f"points, box {size} m)")

    def _subscribe_scene(self):
        qos = QoSProfile(depth=2, history=HistoryPolicy.KEEP_LAST,
                         reliability=(ReliabilityPolicy.RELIABLE if self._values["scene_reliability"]
                                      == "reliable" else qos_profile_sensor_data.reliability))
        events = SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible_qos)
        return self.create_subscription(PointCloud2, "scene_cloud", self._on_scene, qos,
                                        event_callbacks=events)

    def _on_incompatible_qos(self, event) -> None:
        self._warn("qos_mismatch", "scene_cloud: a publisher's QoS is incompatible with this "
                   f"subscription (policy id {event.last_policy_kind}); set scene_reliability "
                   "to match the publisher (reliable vs best_effort)")

    def settings(self) -> PredictSettings:
        return settings_from_values(self._values)

    # ----------------------------------------------------------------- parameters
    def _on_set_parameters(self, params) -> SetParametersResult:
        """Validate a change as a whole; a model change loads the new weights first."""
        proposed = dict(self._values)
        for p in params:
            value = list(p.value) if p.name in ARRAY_PARAMS else p.value
            reason = validate(p.name, value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            proposed[p.name] = value
        self._pending_predictor = self._pending_mesh = None
        if any(p.name in MESH_PARAMS for p in params):  # (re)read the file, also when the value is the same
            try:
                self._pending_mesh = (self._open_mesh(proposed),)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if self.model_loaded and any(proposed[k] != self._values[k] for k in MODEL_PARAMS):
            try:
                self._pending_predictor = self._load_predictor(proposed)
            except (ValueError, FileNotFoundError, OSError) as exc:
                return SetParametersResult(successful=False, reason=f"cannot load the model: {exc}")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params) -> None:
        values = dict(self._values)
        for p in params:
            values[p.name] = list(p.value) if p.name in ARRAY_PARAMS else p.value
        old, self._values = self._values, values
        resample = False
        if self._pending_predictor is not None:
            self._predictor, self._pending_predictor = self._pending_predictor, None
            self.get_logger().info(f"model switched: task={values['task']} "
                                   f"model={self._predictor.model_id}")
            resample = True
        if self._pending_mesh is not None:
            (self._mesh,), self._pending_mesh = self._pending_mesh, None
            if self._mesh is not None:
                self._object = None  # a mesh just set is the acting object until the next object_cloud
            resample = True
        if resample:
            self._sample_mesh()
        if values["input_to_gravity"] != old["input_to_gravity"]:
            self._to_gravity = geometry.transform_from_xyz_rpy(values["input_to_gravity"])
        if self._io and any(values[k] for k in TF_PARAMS):
            try:
                self._start_tf()
            except NodeStartError as exc:  # clouds are then rejected with tf_unavailable
                self._warn("tf_unavailable", str(exc))
        if values["scene_reliability"] != old["scene_reliability"] and self._scene_sub is not None:
            self.destroy_subscription(self._scene_sub)
            self._scene_sub = self._subscribe_scene()

    # ----------------------------------------------------------------- callbacks
    def _on_object(self, msg) -> None:
        cached = self._object
        if cached is not None and _same_header(cached[1].header, msg.header) \
                and cached[1].width == msg.width:
            return  # the same cloud through the second object_cloud reader
        self._stats.count("object_received")
        try:
            obj, notes = decode_object_points(msg, self._values["max_input_points"])
        except InputError as exc:
            self._warn(exc.kind, str(exc))
            return
        self._notes(notes)
        self._object = (obj, msg)

    def _on_scene(self, msg) -> None:
        self._stats.scene_arrived()
        if self._values["trigger"] == "service":
            return  # topic-driven prediction is off; the count still shows the input rate
        slot = self._slot
        if slot is not None and slot.put((msg, time.perf_counter())):
            self._stats.count("dropped")

    def _work(self, slot: LatestSlot) -> None:
        while not slot.closed:
            item = slot.take(timeout=0.25)
            if item is None:
                continue
            msg, received = item
            try:
                result, outcome = self._predict(msg, None, task=None, top_k=None)
                self._publish(result.header, result, outcome)
                self._stats.processed((time.perf_counter() - received) * 1e3, outcome.inference_ms,
                                      self._input_age_ms(msg.header.stamp))
            except InputError as exc:
                self._warn(exc.kind, str(exc))
            except Exception as exc:  # the node must never die on one input
                if slot.closed:
                    return
                self._warn("internal", f"prediction failed: {type(exc).__name__}: {exc}")

    def _input_age_ms(self, stamp) -> float | None:
        """Now minus ``stamp`` on the node's clock, in ms; None for an unstamped (zero) cloud."""
        nanoseconds = messages.stamp_ns(stamp)
        if nanoseconds == 0:
            return None
        return (self.get_clock().now().nanoseconds - nanoseconds) / 1e6

    def _on_service(self, request, response):
        self._stats.count("service_calls")
        try:
            if self._values["trigger"] == "topic":
                raise InputError("service_disabled", "the predict service is off (trigger=topic)")
            obj_msg = request.acting_object if request.acting_object.width * request.acting_object.height else None
            result, _ = self._predict(request.scene, obj_msg, task=request.task or None,
                                      top_k=int(request.top_k) or None)
            response.success, response.message, response.result = True, "", result
        except Exception as exc:
            reason = str(exc) if isinstance(exc, (ValueError, FileNotFoundError)) else \
                f"prediction failed: {type(exc).__name__}: {exc}"
            self._stats.count("service_failures")
            self._warn(getattr(exc, "kind", "service"), f"predict service: {reason}")
            response.success, response.message = False, reason
        return response

    # ----------------------------------------------------------------- work
    def _predict(self, scene_msg, object_msg, task: str | None, top_k: int | None):
        """Decode, predict, build the result -> (AffordanceResult, Outcome); InputError on bad input."""
        values = self._values
        frames = self._frames(scene_msg.header)
        scene = decode_scene(scene_msg, frames.to_gravity, values["max_input_points"])
        self._notes(scene.notes)
        obj = self._acting_object(object_msg, frames)
        predictor, task_name = self._predictor, values["task"]
        if task and task != task_name:
            try:
                predictor, task_name = self._predictors.get(task, "", values["device"], values["dtype"]), task
            except ValueError as exc:
                raise InputError("unknown_task", str(exc)) from None
        with self._model_lock:
            outcome = predict_scene(predictor, scene, obj, self.settings(), frames.to_gravity,
                                    top_k=top_k, to_output=frames.to_output)
        self._stats.count("start_collisions", outcome.start_collisions)
        xyz_out = scene.xyz_input if frames.output_is_input else \
            geometry.apply_transform(frames.to_output, scene.xyz)
        cloud = messages.affordance_cloud(frames.header, xyz_out, outcome.heat)
        result = messages.affordance_result(frames.header, task_name, cloud, outcome,
                                            predictor.model_id)
        return result, outcome

    def _frames(self, header) -> geometry.OutputFrames:
        """The transforms of one scene cloud (fixed, or from TF at its stamp); InputError when
        a transform cannot be had within ``tf_timeout_s``."""
        v = self._values
        scene_frame, gravity_frame = header.frame_id, v["gravity_frame"]
        out_frame = v["output_frame"] or scene_frame
        stamp_ns = messages.stamp_ns(header.stamp)
        if gravity_frame:
            to_gravity = self._lookup(gravity_frame, scene_frame, stamp_ns, "scene cloud")
        else:
            to_gravity = self._to_gravity
        if out_frame == scene_frame:
            to_output = geometry.invert(to_gravity)
        elif gravity_frame and out_frame == gravity_frame:
            to_output = np.eye(4)
        else:
            to_output = self._lookup(out_frame, scene_frame, stamp_ns, "output") @ geometry.invert(to_gravity)
        return geometry.OutputFrames(to_gravity=to_gravity, to_output=to_output,
                                     header=messages.stamped_header(header.stamp, out_frame),
                                     output_is_input=out_frame == scene_frame, stamp_ns=stamp_ns)

    def _lookup(self, target: str, source: str, stamp_ns: int, what: str) -> np.ndarray:
        if not source:
            raise InputError("no_frame_id", f"the {what} has no frame_id; gravity_frame / output_frame "
                             "need the frame a cloud is in")
        tf = self._tf
        if tf is None:
            raise InputError("tf_unavailable", "no TF listener is running")
        try:
            return tf.lookup(target, source, stamp_ns, self._values["tf_timeout_s"])
        except TransformError as exc:
            raise InputError(f"tf_{exc.kind}", f"{what}: no transform {source} -> {target} at "
                             f"{stamp_ns / 1e9:.3f} s within tf_timeout_s="
                             f"{self._values['tf_timeout_s']:g}: {exc}") from None

    def _acting_object(self, object_msg, frames) -> np.ndarray:
        """The acting object [m, 3] oriented in the gravity frame: ``object_msg`` (a service
        request's), else the latest object_cloud, else the object_mesh samples.

        With ``gravity_frame`` set an object cloud is turned from its own frame_id by TF at the
        scene's stamp (the object as held when the scene was seen); without it, it is taken as
        oriented like the scene's frame.  Mesh samples are oriented like the scene's frame.
        """
        values = self._values
        if object_msg is not None:
            xyz, notes = decode_object_points(object_msg, values["max_input_points"])
            self._notes(notes)
        else:
            cached, mesh_cloud = self._object, self._mesh_cloud
            if cached is not None:  # an object_cloud message wins over object_mesh
                xyz, object_msg = cached
            elif mesh_cloud is not None:
                return orient_object(mesh_cloud, frames.to_gravity, "object_mesh")
            else:
                raise InputError("no_object", "no acting object yet: publish its cloud on "
                                 f"{self._object_subs[0].topic_name} before the scene, or set "
                                 "the object_mesh parameter")
        rotation = frames.to_gravity
        if values["gravity_frame"]:
            rotation = self._lookup(values["gravity_frame"], object_msg.header.frame_id,
                                    frames.stamp_ns, "object cloud")
        return orient_object(xyz, rotation)

    def _publish(self, header, result, outcome) -> None:
        self._pub_cloud.publish(result.affordance_cloud)
        self._pub_poses.publish(messages.pose_array(header, outcome.suggestions))
        self._pub_result.publish(result)
        if self._values["publish_markers"]:
            self._pub_markers.publish(markers.marker_array(header, outcome.suggestions,
                                                           outcome.object_size))

    # ----------------------------------------------------------------- reporting
    def _warn(self, kind: str, message: str, rejected: bool = True) -> None:
        """Throttled (per kind) warning + diagnostic entry."""
        self._stats.error(kind, message, rejected=rejected)
        now = time.monotonic()
        if now - self._last_warn.get(kind, -1e9) >= self._values["warn_throttle_s"]:
            self._last_warn[kind] = now
            self.get_logger().warning(f"[{kind}] {message}")

    def _notes(self, notes) -> None:
        for kind, message in notes:
            self._stats.count("notes")
            self._warn(kind, message, rejected=False)

    def _diagnostic_info(self) -> dict:
        """The ``info`` of :func:`diagnostic_array` for the node's current state."""
        pred = self._predictor
        return dict(task=self._values["task"], device=str(pred.device) if pred else "",
                    model_id=str(pred.model_id) if pred else "", trigger=self._values["trigger"],
                    has_object=self._object is not None or self._mesh_cloud is not None,
                    object_source=("object_cloud" if self._object is not None else
                                   "object_mesh" if self._mesh_cloud is not None else ""),
                    model_error=self._model_error, gravity_frame=self._values["gravity_frame"],
                    output_frame=self._values["output_frame"],
                    dtype=pred.dtype if pred else "", dtype_fallback=(pred.dtype_warning or "") if pred else "",
                    score_calibration=score_calibration(pred))

    def _publish_diagnostics(self) -> None:
        info = self._diagnostic_info()
        self._pub_diag.publish(diagnostic_array(self.get_clock().now().to_msg(),
                                                self.get_fully_qualified_name(),
                                                self._stats.snapshot(), info))

    def stats(self) -> dict:
        """Current statistics (see :class:`NodeStats`)."""
        return self._stats.snapshot()

    def shutdown(self) -> None:
        """Stop the worker thread and the topics (called before destroy_node)."""
        self.stop_io()



class AffordanceNode(AffordanceBase, Node):
    """O2O-Afford perception node (``affordance_node``): loads and starts at construction.

    Raises :class:`NodeStartError` when a parameter is invalid or the weights cannot be
    loaded.  See the module docstring and docs/node.md.
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._init_shared()
        self.load_model()
        self.start_io()
        self.start_diagnostics()
        self.get_logger().info(
            f"ready: task={self._values['task']} model={self._predictor.model_id} "
            f"device={self._predictor.device} dtype={self._predictor.dtype} "
            f"trigger={self._values['trigger']}")



def _same_header(a, b) -> bool:
    return (a.stamp.sec, a.stamp.nanosec, a.frame_id) == (b.stamp.sec, b.stamp.nanosec, b.frame_id)
