"""``o2o replay BAG --offline``: the node's predictions over a bag's scene clouds, without ROS.

Each scene cloud of the bag goes through what the node does with it - the same pure code:
:func:`o2o_afford_ros.inputs.decode_scene`, the acting object from the latest object cloud
recorded before it (:func:`~o2o_afford_ros.inputs.decode_object`; else ``object_mesh``, as
in the node), then :func:`o2o_afford_ros.pipeline.predict_scene` - with the node's parameter
values: the declared defaults (:mod:`o2o_afford_ros.params`) with ``--param`` overrides.
Frames: the fixed ``input_to_gravity`` parameter; TF (``/tf``, ``/tf_static``,
``gravity_frame``, ``output_frame``) is applied only when the bag is replayed into a running
node.  Messages are decoded with rosbags (:func:`o2o_afford_ros.tools.bag.deserialize`): no rclpy.

Output folder (``OUT``), one file per scene cloud of the window plus an index:

- ``OUT/results.json``: ``{"bag", "task", "weights", "model_id", "parameters" (the node values
  used), "scene_topic", "object_topic", "window_ns": [lo, hi], "clouds": [...]}``; each cloud
  ``{"index", "bag_time_ns", "stamp": {"sec", "nanosec"}, "frame_id", "points" (valid points),
  "status" ("ok" or the node's warning kind: no_object, empty_cloud, bad_format, ...),
  "message", "inference_ms", "object_time_ns", "file", "suggestions": [{"position",
  "orientation_xyzw", "contact_point", "approach", "score", "point_index"}]}`` (best first,
  in the cloud's frame, metres).
- ``OUT/clouds/NNNNNN.npz`` (status ok): ``xyz`` [N, 3] f32 valid points (input frame, input
  order), ``heat`` [N] f32 in [0, 1], ``valid_index`` [N] i64 (row in the recorded cloud),
  ``stamp_ns`` (header stamp, int64), ``bag_time_ns``, and the suggestions as arrays
  ``position`` [k, 3], ``orientation_xyzw`` [k, 4], ``contact_point`` [k, 3], ``score`` [k],
  ``point_index`` [k].  :func:`load` reads a folder back.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from o2o_afford_ros import geometry, params
from o2o_afford_ros.inputs import InputError, decode_object, decode_scene, orient_object
from o2o_afford_ros.messages import stamp_ns
from o2o_afford_ros.pipeline import predict_scene, settings_from_values
from o2o_afford_ros.tools import bag as bagio


def node_values(task: str, weights: str = "", overrides: dict | None = None) -> dict:
    """The node's parameter values: declared defaults, then ``task``/``weights``, then
    ``overrides`` {name: value}; ValueError names a bad or unknown one."""
    values = params.defaults()
    for name, value in {"task": task, "weights": weights, **(overrides or {})}.items():
        spec = params.PARAMS_BY_NAME.get(name)
        if spec is None:
            raise ValueError(f"unknown node parameter {name!r}")
        if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        reason = params.validate(name, value)
        if reason:
            raise ValueError(reason)
        values[name] = value
    return values


def parse_param(item: str) -> tuple[str, object]:
    """``NAME:=VALUE`` (the value read as YAML, as ``--ros-args -p``) -> (name, value)."""
    import yaml

    name, sep, text = item.partition(":=")
    if not sep or not name:
        raise ValueError(f"--param wants NAME:=VALUE, got {item!r}")
    return name, yaml.safe_load(text) if text else ""


def _suggestion_dict(s) -> dict:
    approach = getattr(s, "approach", None)
    return {"position": [float(v) for v in s.position],
            "orientation_xyzw": [float(v) for v in s.orientation_xyzw],
            "contact_point": [float(v) for v in s.contact_point],
            "approach": None if approach is None else [float(v) for v in approach],
            "score": float(s.score), "point_index": int(s.point_index)}


def _save_cloud(path: Path, scene, outcome, stamp_ns: int, bag_time_ns: int) -> None:
    sug = outcome.suggestions
    np.savez(path, xyz=scene.xyz_input.astype(np.float32), heat=outcome.heat.astype(np.float32),
             valid_index=scene.valid_index.astype(np.int64), stamp_ns=np.int64(stamp_ns),
             bag_time_ns=np.int64(bag_time_ns),
             position=np.asarray([s.position for s in sug], np.float64).reshape(-1, 3),
             orientation_xyzw=np.asarray([s.orientation_xyzw for s in sug], np.float64).reshape(-1, 4),
             contact_point=np.asarray([s.contact_point for s in sug], np.float64).reshape(-1, 3),
             score=np.asarray([s.score for s in sug], np.float32),
             point_index=np.asarray([s.point_index for s in sug], np.int64))


def default_out(bag_path: str | Path, task: str) -> Path:
    """Where results go by default: beside the bag, ``<bag>.affordance-<task>/``."""
    p = Path(bag_path)
    return p.with_name(f"{p.stem if p.is_file() else p.name}.affordance-{task}")


def _clear(out: Path) -> None:
    """Remove the files an earlier run wrote to ``out`` (only ours: results.json, clouds/*.npz)."""
    (out / "results.json").unlink(missing_ok=True)
    for f in (out / "clouds").glob("[0-9]*.npz"):
        f.unlink()


def run(bag_path: str | Path, out: str | Path | None, task: str, weights: str = "",
        overrides: dict | None = None, scene_topic: str = "auto", object_topic: str = "auto",
        start_s: float = 0.0, duration_s: float | None = None, progress: bool = True) -> dict:
    """Predict every scene cloud of the bag's window and write ``out`` (format: module
    docstring) -> the results.json content."""
    from o2o_afford_ros.predictor_cache import PredictorCache, resolve_weights

    values = node_values(task, weights, overrides)
    info = bagio.info(bag_path)
    obj_topic = bagio.pick_cloud_topic(info, object_topic, "object_cloud")
    scene = bagio.pick_cloud_topic(info, scene_topic, "scene_cloud", exclude=[obj_topic or ""])
    if scene is None:
        raise bagio.BagError(f"cannot tell which PointCloud2 topic of {bag_path} is the scene "
                             f"({', '.join(info.clouds()) or 'none'}): pass --scene-topic")
    lo, hi = bagio.window(info, start_s, duration_s)
    predictor = PredictorCache().get(values["task"], values["weights"], values["device"], values["dtype"])
    settings = settings_from_values(values)
    to_gravity = geometry.transform_from_xyz_rpy(values["input_to_gravity"])
    mesh_xyz = _mesh_object(values, predictor, to_gravity)
    out = Path(out) if out else default_out(bag_path, values["task"])
    (out / "clouds").mkdir(parents=True, exist_ok=True)
    _clear(out)

    records = bagio.prelude(bag_path, lo, keep_last=[obj_topic] if obj_topic else [])
    records_iter = _chain(records, bagio.read(bag_path, [t for t in (scene, obj_topic) if t], lo, hi))
    clouds: list[dict] = []
    obj = None  # (gravity-oriented object points, its bag time) or an InputError
    bar = _progress(info.topics[scene][1] if start_s == 0 and duration_s is None else None, progress)
    try:
        for rec in records_iter:
            msg = bagio.deserialize(rec)
            if rec.topic == obj_topic:
                try:
                    obj = (decode_object(msg, to_gravity, values["max_input_points"])[0], rec.time_ns)
                except InputError as exc:
                    obj = exc
                continue
            clouds.append(_one_scene(msg, rec, len(clouds), obj, mesh_xyz, predictor, settings,
                                     to_gravity, values, out))
            bar.update(1)
    finally:
        bar.close()
    index = {"bag": str(Path(bag_path).resolve()), "task": values["task"],
             "weights": str(resolve_weights(values["task"], values["weights"])),
             "model_id": str(predictor.model_id),
             "parameters": values, "scene_topic": scene, "object_topic": obj_topic,
             "window_ns": [lo, min(hi, info.end_ns)], "clouds": clouds}
    (out / "results.json").write_text(json.dumps(index, indent=1) + "\n")
    return index


def _one_scene(msg, rec, i: int, obj, mesh_xyz, predictor, settings, to_gravity, values, out: Path) -> dict:
    stamp = msg.header.stamp
    entry = {"index": i, "bag_time_ns": rec.time_ns,
             "stamp": {"sec": int(stamp.sec), "nanosec": int(stamp.nanosec)},
             "frame_id": str(msg.header.frame_id), "points": 0, "status": "ok", "message": "",
             "inference_ms": None, "object_time_ns": None, "file": None, "suggestions": []}
    try:
        if isinstance(obj, InputError):
            raise obj
        if obj is None and mesh_xyz is None:
            raise InputError("no_object", "no acting object yet: no object cloud recorded before "
                                          "this scene and no object_mesh parameter")
        object_xyz = obj[0] if obj is not None else mesh_xyz
        scene = decode_scene(msg, to_gravity, values["max_input_points"])
        outcome = predict_scene(predictor, scene, object_xyz, settings, to_gravity)
    except InputError as exc:
        return entry | {"status": exc.kind, "message": str(exc)}
    name = f"clouds/{i:06d}.npz"
    _save_cloud(out / name, scene, outcome, stamp_ns(stamp), rec.time_ns)
    return entry | {"points": int(len(scene.xyz)), "inference_ms": round(outcome.inference_ms, 3),
                    "object_time_ns": None if obj is None else obj[1], "file": name,
                    "suggestions": [_suggestion_dict(s) for s in outcome.suggestions]}


def _mesh_object(values: dict, predictor, to_gravity):
    """The ``object_mesh`` parameter's surface samples (as the node takes them), or None."""
    if not values["object_mesh"]:
        return None
    from o2o_core.io.mesh import MeshSurface

    mesh = MeshSurface(values["object_mesh"], values["object_mesh_scale"], values["object_mesh_frame"])
    return orient_object(mesh.cloud(int(predictor.model.preset.n_object)), to_gravity, "object_mesh")


def _chain(first: Iterable, rest: Iterable):
    yield from first
    yield from rest


def _progress(total: int | None, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="cloud", desc="replay --offline", file=sys.stderr,
                disable=not enabled, dynamic_ncols=True)


def load(out: str | Path) -> tuple[dict, dict[int, dict]]:
    """Read a results folder -> (results.json content, {cloud index: arrays of its npz})."""
    out = Path(out)
    index = json.loads((out / "results.json").read_text())
    arrays = {}
    for c in index["clouds"]:
        if c["file"]:
            with np.load(out / c["file"]) as z:
                arrays[c["index"]] = {k: z[k] for k in z.files}
    return index, arrays
