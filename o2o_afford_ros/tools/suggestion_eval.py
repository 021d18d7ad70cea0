"""``o2o eval-suggestions``: simulate the start poses the node hands a planner (closed loop).

For scene ``j`` of each (task, split), with its own seed (the rule:
:func:`sim_datagen.generation.suggestion_trials.eval_scene_seed`), one job:

1. builds, settles and scans the scene and draws the held acting object exactly as
   ``o2o datagen`` does (:func:`~sim_datagen.generation.suggestion_trials.held_scene`:
   the generator's scene step with one sampled trial);
2. hands the scan (x, y, z, as a camera in cambase would publish it: z up, sensor at the
   origin; no normals unless ``scan_normals``) and the held object's cloud to the node's
   own code: :func:`o2o_afford_ros.inputs.decode_scene` / ``decode_object`` and
   :func:`o2o_afford_ros.pipeline.predict_scene`, with the node's parameter values
   (declared defaults plus overrides, :func:`o2o_afford_ros.tools.replay_offline.node_values`),
   once per method (weights);
3. simulates every suggestion as the trial datagen would run at its point and yaw
   (:func:`~sim_datagen.generation.suggestion_trials.suggestion_trial`, then
   ``env.run_trial``), the same way for the baselines: ``oracle_draws`` uniformly random
   applicable points at the held yaw (the first ``top_k`` are the random baseline) and,
   for placement and fitting, the geometric heuristic's ``top_k`` picks
   (:mod:`o2o_core.evaluation.suggestion_heuristic`).  A (point, yaw) met twice in a scene
   is simulated once.

Each finished job appends one JSON line to ``RECORDS/records.jsonl`` (in the parent
process, flushed), so an interrupted run resumes where it stopped: a rerun with the same
settings skips the scenes already there (a torn last line is ignored and redone); other
settings are refused (``RECORDS/plan.json``).  The summary is computed from the records in
scene order (:mod:`o2o_afford_ros.tools.suggestion_summary`), so it does not depend on
``workers`` or on interruptions.

Record (one line per scene): ``{"task", "split", "index", "seed", "scene_seed",
"scene_category", "attempts", "held": {"category", "index", "yaw", "scale"},
"methods": {name: {"model_id", "suggestions": [trial...]}},
"random": [trial...], "heuristic": [trial...] | null, "simulated", "seconds": {"scene", "predict", "simulate", "total", "inference_ms": {name: ms}}}``
(timings only under ``seconds``)
with trial = ``{"point_index", "yaw", "score", "label" (true/false/null: discarded),
"reason", "pose_gap_m"}`` (``pose_gap_m``: distance from the suggested box centre to the
simulated start's box centre; the suggestion's box is its cloud's, the trial's the
collision geometry's).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np

SCHEMA = "o2o-eval-suggestions/1"
RECORDS_NAME = "records.jsonl"
PLAN_NAME = "plan.json"


@dataclass
class SuggestionEvalConfig:
    """Settings of one ``o2o eval-suggestions`` run.

    ``methods``: name -> checkpoint path; ``{task}`` in a path is replaced by the task
    (default ``{"ours": ""}``: the shipped weights of each task).  ``node_params``: node
    parameter overrides (``top_k`` there is overridden by ``top_k``).
    """

    tasks: list
    splits: list
    scenes: int
    records: str
    seed: int = 0
    workers: int = 1
    methods: dict = field(default_factory=lambda: {"ours": ""})
    top_k: int = 5
    oracle_draws: int = 20
    node_params: dict = field(default_factory=dict)
    scan_normals: bool = False
    n_points: int = 10000
    object_points: int = 1000
    camera: dict = field(default_factory=lambda: {"backend": "open3d"})
    env_config: dict = field(default_factory=dict)
    env_factory: str = "sim_datagen.generation.shard_worker:make_default_env"
    max_scene_attempts: int = 200

    def validate(self) -> SuggestionEvalConfig:
        from o2o_core.categories import SPLITS
        from o2o_core.tasks import TASK_NAMES

        for task in self.tasks:
            if task not in TASK_NAMES:
                raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASK_NAMES)}")
        for split in self.splits:
            if split not in SPLITS:
                raise ValueError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
        if not self.tasks or not self.splits:
            raise ValueError("name at least one task and one split")
        for name in ("scenes", "workers", "top_k", "oracle_draws", "n_points", "object_points"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if not self.methods:
            raise ValueError("no methods to evaluate")
        for name in self.methods:
            if not name or name in ("random", "heuristic", "oracle") or "=" in name:
                raise ValueError(f"bad method name {name!r} (random, heuristic and oracle are the baselines)")
        for task in self.tasks:
            self.node_values(task, next(iter(self.methods.values())))    # bad parameters fail here
        return self

    def weights_path(self, task: str, name: str) -> Path:
        """The checkpoint of method ``name`` for ``task`` (FileNotFoundError when absent)."""
        from o2o_afford_ros.predictor_cache import resolve_weights

        return resolve_weights(task, str(self.methods[name]).replace("{task}", task))

    def node_values(self, task: str, weights) -> dict:
        """The node's parameter values for ``task`` with these overrides."""
        from o2o_afford_ros.tools.replay_offline import node_values

        return node_values(task, str(weights), {**self.node_params, "top_k": int(self.top_k)})

    def identity(self) -> dict:
        """Everything that changes a record (a resume must repeat it): the settings less
        ``workers`` and ``records``, the scene count excluded too (more scenes = more jobs),
        plus the weights' sha256 per task and method."""
        d = asdict(self)
        for key in ("workers", "records", "scenes"):
            d.pop(key)
        d["weights"] = {task: {name: _file_sha256(self.weights_path(task, name)) for name in self.methods}
                        for task in self.tasks}
        d["schema"] = SCHEMA
        return json.loads(json.dumps(d))


def _file_sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class SceneJob:
    """One scene's work (picklable).  ``config``: ``asdict(SuggestionEvalConfig)``."""

    task: str
    split: str
    index: int
    seed: int
    config: dict

    @property
    def name(self) -> str:
        return f"{self.task}/{self.split}/{self.index}"

    @property
    def key(self) -> tuple:
        return (self.task, self.split, int(self.index))


def plan_jobs(cfg: SuggestionEvalConfig) -> list[SceneJob]:
    """Every scene job of the run, in (task, split, index) order."""
    from sim_datagen.generation.suggestion_trials import eval_scene_seed

    config = asdict(cfg)
    return [SceneJob(task, split, j, eval_scene_seed(cfg.seed, task, split, j), config)
            for task in cfg.tasks for split in cfg.splits for j in range(int(cfg.scenes))]


# ------------------------------------------------------------------ the job (worker process)
_PREDICTORS = None


def _predictor(task: str, weights: Path, values: dict):
    global _PREDICTORS
    from o2o_afford_ros.predictor_cache import PredictorCache

    if _PREDICTORS is None:
        _PREDICTORS = PredictorCache()
    return _PREDICTORS.get(task, str(weights), values["device"], values["dtype"])


def xyz_cloud(xyz: np.ndarray):
    """A duck-typed sensor_msgs/PointCloud2 with float32 x, y, z of ``xyz`` [n, 3] (what
    :mod:`o2o_afford_ros.pointcloud2`'s readers accept; no ROS needed)."""
    from o2o_afford_ros.pointcloud2 import FLOAT32

    pts = np.ascontiguousarray(np.asarray(xyz, dtype=np.float32))
    fields = [SimpleNamespace(name=n, offset=4 * i, datatype=FLOAT32, count=1) for i, n in enumerate("xyz")]
    return SimpleNamespace(height=1, width=len(pts), fields=fields, is_bigendian=False, point_step=12,
                           row_step=12 * len(pts), data=pts.tobytes(), is_dense=True)


def _cloud_with_normals(xyz: np.ndarray, normals: np.ndarray):
    from o2o_afford_ros.pointcloud2 import FLOAT32

    pts = np.ascontiguousarray(np.concatenate([xyz, normals], axis=1).astype(np.float32))
    names = ("x", "y", "z", "normal_x", "normal_y", "normal_z")
    fields = [SimpleNamespace(name=n, offset=4 * i, datatype=FLOAT32, count=1) for i, n in enumerate(names)]
    return SimpleNamespace(height=1, width=len(pts), fields=fields, is_bigendian=False, point_step=24,
                           row_step=24 * len(pts), data=pts.tobytes(), is_dense=True)


class _Simulator:
    """Runs a scene's trials through the env, once per (point, yaw)."""

    def __init__(self, env, hs, task: str):
        self.env, self.hs, self.task = env, hs, task
        self.cache: dict = {}
        self.seconds = 0.0

    def run(self, point_index: int, yaw: float, score=None, position=None) -> dict:
        from sim_datagen.generation.suggestion_trials import suggestion_trial

        key = (int(point_index), round(float(yaw), 6))
        if key not in self.cache:
            trial = suggestion_trial(self.env, self.hs.built, self.hs.held, point_index, yaw)
            t0 = time.perf_counter()
            outcome = self.env.run_trial(self.hs.built.scene, trial)
            self.seconds += time.perf_counter() - t0
            self.cache[key] = (None if outcome.label is None else bool(outcome.label), str(outcome.reason),
                               _start_centre(self.env, self.hs, trial))
        label, reason, centre = self.cache[key]
        gap = None
        if position is not None and centre is not None:
            gap = round(float(np.linalg.norm(np.asarray(position, float) - centre)), 6)
        return {"point_index": int(point_index), "yaw": round(float(yaw), 6),
                "score": None if score is None else round(float(score), 6),
                "label": label, "reason": reason, "pose_gap_m": gap}


def _start_centre(env, hs, trial):
    """[3] cambase box centre of the simulated start (the collision geometry's box), or
    None where the env sets the start itself (stacking)."""
    if hasattr(env, "trial_at_point"):
        return None
    from sim_datagen.envs.acting import cambase_box

    c2w = np.asarray(hs.built.scan.cambase2world, dtype=np.float64)
    _, size = cambase_box(trial.acting, trial.yaw, trial.scale, c2w)
    point_cb = c2w[:3, :3].T @ (np.asarray(trial.point_world, float) - c2w[:3, 3])
    return env.spec.start_center(point_cb, size)


def run_scene_job(job: SceneJob, progress=None) -> dict:
    """Evaluate one scene -> its record (module docstring).  ``progress`` gets ``put((1, 0))``."""
    import torch

    from o2o_afford_ros import geometry
    from o2o_afford_ros.inputs import decode_object, decode_scene
    from o2o_afford_ros.pipeline import predict_scene, settings_from_values
    from o2o_core.evaluation.suggestion_heuristic import HEURISTIC_TASKS, heuristic_suggestions
    from o2o_core.inference.normals import estimate_normals
    from o2o_core.inference.yaw import yaw_grid
    from o2o_core.tasks import task_masks
    from sim_datagen.generation.shard_worker import env_and_camera
    from sim_datagen.generation.suggestion_trials import held_scene, random_applicable

    t_start = time.perf_counter()
    cfg = SuggestionEvalConfig(**job.config)
    if cfg.workers > 1:
        torch.set_num_threads(1)        # one core per worker process
    identity = {"task": job.task, "split": job.split, "n_points": int(cfg.n_points),
                "object_points": int(cfg.object_points), "camera": dict(cfg.camera),
                "env_config": dict(cfg.env_config), "env_factory": cfg.env_factory, "trials_per_scene": 1}
    env, camera = env_and_camera(identity)
    hs = held_scene(env, camera, identity, np.random.default_rng(job.seed), cfg.max_scene_attempts)
    t_scene = time.perf_counter()
    scan, held = hs.built.scan, hs.held
    sim = _Simulator(env, hs, job.task)
    methods, inference_ms, predict_s = {}, {}, 0.0
    settings = None
    for name in cfg.methods:
        weights = cfg.weights_path(job.task, name)
        values = cfg.node_values(job.task, weights)
        settings = settings_from_values(values)
        to_gravity = geometry.transform_from_xyz_rpy(values["input_to_gravity"])
        cloud = (_cloud_with_normals(scan.xyz, scan.normals) if cfg.scan_normals else xyz_cloud(scan.xyz))
        scene_input = decode_scene(cloud, to_gravity, values["max_input_points"])
        object_xyz, _ = decode_object(xyz_cloud(held.object_xyz), to_gravity, values["max_input_points"])
        predictor = _predictor(job.task, weights, values)
        t0 = time.perf_counter()
        outcome = predict_scene(predictor, scene_input, object_xyz, settings, to_gravity)
        predict_s += time.perf_counter() - t0
        # suggestions are in the input frame = cambase here; point_index: rows of the scan
        inference_ms[name] = round(outcome.inference_ms, 3)
        methods[name] = {"model_id": str(predictor.model_id), "suggestions": [sim.run(s.point_index, s.yaw, s.score, s.position)
                                         for s in outcome.suggestions]}
        _tick(progress)
    rng = np.random.default_rng([job.seed, 1])             # the baselines' own stream
    draws = random_applicable(hs.built.applicable, cfg.oracle_draws, rng)
    random = [sim.run(i, 0.0) for i in draws]
    heuristic = None
    if job.task in HEURISTIC_TASKS:
        normals = scan.normals if cfg.scan_normals else estimate_normals(
            np.asarray(scan.xyz, np.float32), sensor_origin=settings.sensor_position)
        applicable, _ = task_masks(job.task, scan.xyz, normals)
        picks = heuristic_suggestions(job.task, scan.xyz, normals, applicable, held.object_xyz,
                                      yaw_grid(settings.yaw_samples), top_k=cfg.top_k,
                                      min_distance=settings.min_distance)
        heuristic = [sim.run(i, yaw, score) for i, yaw, score in picks]
    _tick(progress)
    meta = hs.built.scene.meta
    return {"task": job.task, "split": job.split, "index": int(job.index), "seed": int(job.seed),
            "scene_seed": int(hs.built.scene.seed), "scene_category": str(meta.get("scene_category", "unknown")),
            "attempts": int(hs.attempts),
            "held": {"category": str(held.acting.category), "index": int(getattr(held.acting, "index", -1)),
                     "yaw": round(float(held.yaw), 6), "scale": round(float(held.scale), 6)},
            "methods": methods, "random": random, "heuristic": heuristic, "simulated": len(sim.cache),
            "seconds": {"scene": round(t_scene - t_start, 3), "predict": round(predict_s, 3),
                        "simulate": round(sim.seconds, 3), "total": round(time.perf_counter() - t_start, 3),
                        "inference_ms": inference_ms}}


def _tick(progress) -> None:
    if progress is not None:
        progress.put((1, 0))


# ------------------------------------------------------------------ records and resume
def read_records(directory: Path) -> dict:
    """Finished records of ``directory`` keyed (task, split, index); a torn line is skipped."""
    path = Path(directory) / RECORDS_NAME
    out: dict = {}
    if not path.exists():
        return out
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue                                    # an interrupted write: redone
        out[(rec["task"], rec["split"], int(rec["index"]))] = rec
    return out


def _check_plan(directory: Path, identity: dict) -> None:
    path = directory / PLAN_NAME
    if path.exists():
        old = json.loads(path.read_text())
        diff = sorted(k for k in set(old) | set(identity) if old.get(k) != identity.get(k))
        if diff:
            raise ValueError(f"{directory} holds records made with other settings ({', '.join(diff)} differ); "
                             f"rerun with the same settings to resume, or use another --records folder")
        return
    directory.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(identity, indent=1, sort_keys=True) + "\n")


def _append(directory: Path, record: dict) -> None:
    import os

    path = directory / RECORDS_NAME
    text = json.dumps(record, sort_keys=True) + "\n"
    with open(path, "a+b") as fh:
        fh.seek(0, os.SEEK_END)
        if fh.tell() > 0:                               # after a torn line, start a fresh one
            fh.seek(-1, os.SEEK_END)
            if fh.read(1) != b"\n":
                fh.write(b"\n")
        fh.write(text.encode())
        fh.flush()
        os.fsync(fh.fileno())


def run(cfg: SuggestionEvalConfig, show_progress: bool = True) -> tuple[dict, list]:
    """Run (or resume) the evaluation -> (summary dict, the records in scene order).

    ``workers == 1`` runs in this process; more use the generator's process pool
    (:func:`sim_datagen.generation.backends.run_local`).
    """
    from tqdm import tqdm

    from o2o_afford_ros.tools.suggestion_summary import scene_seconds, summarise
    from sim_datagen.generation.backends import run_local

    cfg.validate()
    directory = Path(cfg.records).expanduser()
    identity = cfg.identity()
    _check_plan(directory, identity)
    jobs = plan_jobs(cfg)
    done = read_records(directory)
    pending = [j for j in jobs if j.key not in done]
    steps = len(cfg.methods) + 1
    bar = tqdm(total=steps * len(jobs), initial=steps * (len(jobs) - len(pending)), unit="step",
               desc="eval-suggestions", disable=not show_progress, dynamic_ncols=True)
    t0 = time.perf_counter()

    def on_done(job, record):
        _append(directory, record)
        done[job.key] = record

    try:
        if cfg.workers == 1:
            class _Bar:
                def put(self, item):
                    bar.update(item[0])

            for job in pending:
                on_done(job, run_scene_job(job, _Bar()))
        else:
            run_local(pending, cfg.workers, on_done, lambda n, _p: bar.update(n), fn=run_scene_job)
    finally:
        bar.close()
    records = [done[j.key] for j in jobs]
    summary = summarise(cfg, identity, records)
    summary["run"] = {"cpu": _cpu(), "workers": int(cfg.workers), "wall_s": round(time.perf_counter() - t0, 3),
                      "scenes_run": len(pending), "records": _home_relative(directory / RECORDS_NAME),
                      "date": time.strftime("%Y-%m-%d"), "seconds_per_scene": scene_seconds(records)}
    return summary, records


def _home_relative(path: Path) -> str:
    """``path`` with the home directory written as ``~`` (no user paths in stored summaries)."""
    home = Path.home()
    try:
        return str(Path("~") / Path(path).resolve().relative_to(home.resolve()))
    except ValueError:
        return str(path)


def _cpu() -> str:
    from o2o_core.platform.cpu_features import cpu_features

    return cpu_features().model


def default_records_dir(cfg: SuggestionEvalConfig) -> Path:
    """``~/.cache/o2o-afford/eval-suggestions/<digest of the settings>``: one folder per
    settings (so the same command resumes by itself)."""
    import hashlib

    key = {**cfg.identity(), "tasks": cfg.tasks, "splits": cfg.splits}
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
    return Path("~/.cache/o2o-afford/eval-suggestions").expanduser() / f"{'-'.join(cfg.tasks)}-{digest}"

