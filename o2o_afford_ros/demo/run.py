"""``o2o demo`` / ``make demo``: the end-to-end job through ROS 2 topics, two processes.

1. starts the affordance node as its own process (``python -m o2o_afford_ros.node_main``)
   in a private namespace, with the shipped weights (or ``--weights``);
2. in this process, loads (or generates with sim_datagen) a scene scan and an acting
   object for each demo task (placement: a cluttered table; fitting: a cabinet with an open
   drawer), switches the node's ``task`` parameter, publishes ``object_cloud`` and then
   ``scene_cloud`` a few times, and receives ``result``;
3. writes ``<out>/<task>.png`` (heatmap over the scene, top suggestions marked) and
   ``<out>/summary.json`` (poses, scores, latencies, scene provenance), prints the
   top poses with scores and the end-to-end latency (publish -> result received, median
   over repeats after one warm-up) next to the node's inference time;
4. stops the node with SIGINT and checks it exits cleanly.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

FRAME = "o2o_cambase"


def node_environment() -> dict:
    """os.environ plus loopback-only discovery and the project's Fast DDS profile."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    profile = Path(__file__).resolve().parents[2] / "config" / "fastdds_profile.xml"
    if profile.is_file():
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(profile))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def start_node(namespace: str, params: dict, log_path: Path) -> subprocess.Popen:
    """Start the node process with ``params`` (name -> value) under ``namespace``."""
    cmd = [sys.executable, "-m", "o2o_afford_ros.node_main", "--ros-args", "-r", f"__ns:={namespace}"]
    for name, value in params.items():
        cmd += ["-p", f"{name}:={value}"]
    log = open(log_path, "w")
    try:
        return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=node_environment())
    finally:
        log.close()


def stop_node(proc: subprocess.Popen, timeout: float = 20.0) -> int:
    """SIGINT (Ctrl-C) the node and wait -> its exit code (killed after ``timeout``: -9)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return -9
    return proc.returncode


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def run_task(client, demo, repeats: int, timeout: float) -> dict:
    """Publish ``demo``'s object and scene ``repeats`` + 1 times -> summary dict (last result)."""
    from o2o_afford_ros.pointcloud2 import read_points_numpy

    if not client.publish_object(demo.object_xyz, FRAME, confirm_timeout=timeout):
        raise RuntimeError(f"the node did not report the {demo.task} object cloud within {timeout:.0f} s")
    try:
        latencies, inference, result = client.timed_round_trips(demo.scene_xyz, FRAME, repeats, timeout,
                                                                normals=demo.scene_normals)
    except RuntimeError as exc:
        raise RuntimeError(f"{demo.task}: {exc}") from None
    cloud = read_points_numpy(result.affordance_cloud, ["x", "y", "z", "affordance"])
    normals = demo.scene_normals if demo.scene_normals is not None and \
        len(demo.scene_normals) == len(cloud) else None          # every demo point is valid
    return dict(result=result, xyz=cloud[:, :3], heat=cloud[:, 3], normals=normals,
                latency_ms=float(np.median(latencies)), inference_ms=float(np.median(inference)))


def report_task(task: str, summary: dict, out_dir: Path, description: str) -> Path:
    """Print the top poses and latency of one task and write its PNG -> the PNG path."""
    from o2o_core.io import render_heatmap_png

    result = summary["result"]
    print(f"\n== {task} ({description})")
    print(f"   model {result.model_id}, {len(summary['xyz'])} scored points, "
          f"affordance max {summary['heat'].max():.3f} mean {summary['heat'].mean():.3f}")
    for rank, s in enumerate(result.suggestions, 1):
        p, q, c = s.pose.position, s.pose.orientation, s.contact_point
        print(f"   #{rank} score {s.score:.3f}  start pose ({p.x:+.3f}, {p.y:+.3f}, {p.z:+.3f}) m, "
              f"quat xyzw ({q.x:+.3f}, {q.y:+.3f}, {q.z:+.3f}, {q.w:+.3f}); contact "
              f"({c.x:+.3f}, {c.y:+.3f}, {c.z:+.3f}) [point {s.point_index}]")
    if not result.suggestions:
        print("   (no suggestion above min_score)")
    overhead = summary["latency_ms"] - summary["inference_ms"]
    print(f"   end-to-end latency {summary['latency_ms']:.1f} ms (median; publish -> result received "
          f"in this process) = inference {summary['inference_ms']:.1f} ms + {overhead:.1f} ms transport/decode")
    marks = np.array([[s.contact_point.x, s.contact_point.y, s.contact_point.z] for s in result.suggestions],
                     dtype=np.float32).reshape(-1, 3)
    heat = np.asarray(summary["heat"])   # exactly 0 where the task is not applicable (the Predictor's mark)
    path = render_heatmap_png(out_dir / f"{task}.png", summary["xyz"], heat, marks=marks,
                              applicable=heat > 0, normals=summary.get("normals"),
                              title=f"{task}: {description}")
    print(f"   wrote {path}")
    return path


def task_record(task: str, summary: dict, demo) -> dict:
    """JSON-able summary of one task for ``<out>/summary.json``."""
    result = summary["result"]
    return dict(task=task, scene=demo.meta, model_id=result.model_id, points=int(len(summary["xyz"])),
                latency_ms_median=summary["latency_ms"], inference_ms_median=summary["inference_ms"],
                suggestions=[dict(score=float(s.score), point_index=int(s.point_index),
                                  position=[s.pose.position.x, s.pose.position.y, s.pose.position.z],
                                  orientation_xyzw=[s.pose.orientation.x, s.pose.orientation.y,
                                                    s.pose.orientation.z, s.pose.orientation.w],
                                  contact_point=[s.contact_point.x, s.contact_point.y, s.contact_point.z])
                             for s in result.suggestions])


def run_demo(weights: dict[str, str], source: str = "auto", out_dir: str | Path = "demo_out",
             repeats: int = 3, timeout: float = 60.0, seed: int = 0, save: bool = False,
             tasks: tuple[str, ...] | None = None) -> int:
    """The whole demo -> exit code (0 when every task produced a result and the node exited 0).

    ``weights``: task -> checkpoint path ('' = shipped weights); checked before anything starts.
    """
    from o2o_afford_ros.demo import scenes as demo_scenes
    from o2o_afford_ros.demo.client import AffordanceClient
    from o2o_afford_ros.predictor_cache import resolve_weights

    tasks = tuple(tasks or demo_scenes.DEMO_TASKS)
    paths = {t: str(resolve_weights(t, weights.get(t, ""))) for t in tasks}  # FileNotFoundError early
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scenes = {}
    for task in tasks:
        scenes[task] = demo_scenes.get_scene(task, source, seed)
        print(f"scene ready: {scenes[task].describe()}")
        if save:
            for path in demo_scenes.write_shipped(scenes[task]):
                print(f"   saved {path}")
    namespace = f"/o2o_demo_{os.getpid()}"
    log_path = out_dir / "node.log"
    proc = start_node(namespace, {"task": tasks[0], "weights": paths[tasks[0]], "trigger": "topic"}, log_path)
    print(f"node started (pid {proc.pid}, namespace {namespace}, log {log_path})")
    client = AffordanceClient(namespace, node_name="demo_publisher")
    failures, records = [], []
    try:
        if not client.wait_for_node(timeout=90.0):
            raise RuntimeError(f"node did not come up in 90 s (exit code {proc.poll()}); log:\n{_tail(log_path)}")
        for i, task in enumerate(tasks):
            if i > 0:
                ok, reason = client.set_parameters({"task": task, "weights": paths[task]})
                if not ok:
                    raise RuntimeError(f"node refused task {task}: {reason}")
            summary = run_task(client, scenes[task], repeats, timeout)
            if summary["result"].task != task:
                failures.append(f"{task}: result says task {summary['result'].task!r}")
            report_task(task, summary, out_dir, scenes[task].describe().split(": ", 1)[1])
            records.append(task_record(task, summary, scenes[task]))
    except RuntimeError as exc:
        failures.append(str(exc))
    finally:
        client.close()
        code = stop_node(proc)
    if code != 0:
        failures.append(f"node exited with code {code} after SIGINT; log:\n{_tail(log_path)}")
    total = time.perf_counter() - t0
    if failures:
        print("\nDEMO FAILED:\n  " + "\n  ".join(failures), file=sys.stderr)
        return 1
    (out_dir / "summary.json").write_text(json.dumps(dict(tasks=records, total_s=total), indent=2) + "\n")
    print(f"\ndemo done in {total:.1f} s: node stopped cleanly; pictures and summary.json in {out_dir}/")
    return 0
