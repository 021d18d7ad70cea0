"""The Predictor: whole-scene affordance heatmaps, yaw search, pose suggestions.

    pred = Predictor.from_checkpoint("run/checkpoint.safetensors", device="auto", dtype="fp32")
    res = pred.predict(scene_xyz [n, 3], object_xyz [m, 3], yaw_samples=8)
    poses = pred.suggest_poses(res, scene_xyz, object_xyz, top_k=5)

Frames: cambase (z up, metres) for every input and output.  ``predict``:

1. validates the clouds (empty / NaN / bad shape -> ValueError; no point is dropped);
2. takes the scene normals or estimates them by local PCA (normals.py), and computes the
   task's applicable mask (``o2o_core.tasks.task_masks``);
3. turns the acting cloud to ``yaw_samples`` yaws (yaw.py) and runs the scene encoder once
   and the object encoder once on the batch of Y clouds;
   The network sees the point density it was trained at: a scene with more points than
   the preset's ``n_scene`` is encoded on an FPS subset of ``n_scene`` points (and an acting
   cloud above ``n_object`` on an FPS subset of its own); every input point still gets a
   score through step 5;
4. picks k seeds by FPS on the encoded points, scores every (yaw, seed) by the fast exact path
   (fast_kernel.py; ``reference=True`` gives the straightforward path instead);
5. interpolates each yaw's seed logits to all n points (eq. 1), takes the max over yaws,
   applies the sigmoid and zeroes the points that are not applicable.

Scores: with a calibration (``Predictor.calibration``, read by ``from_checkpoint`` from the
sidecar ``<weights>.calibration.json`` when there is one; :mod:`o2o_core.inference.calibration`)
every published score (heatmap, seed and best scores, hence ``suggest_poses``'s scores and
``min_score``) is the calibrated success probability at the natural positive rate;
without one it is the network's sigmoid, a probability at the 50 % prior of its balanced
training batches.  ``seed_logits`` are always the network's raw logits.
"""

from __future__ import annotations

import hashlib
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from o2o_core.inference.inputs import as_cloud, as_normals, positive_int
from o2o_core.platform.devices import resolve_device
from o2o_core.tasks import START_CLEARANCE

DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}


@dataclass
class Prediction:
    """Result of :meth:`Predictor.predict` (numpy arrays, cambase).

    Attributes (scores: calibrated where the Predictor has a calibration, module docstring):
        heatmap: [n] float32 in [0, 1]; 0 where the task is not applicable.
        seed_index: [k] indices of the FPS seeds into the scene.
        seed_scores: [k] probabilities (Y = 1) or [k, Y] (one column per yaw).
        best_yaw: [k] radians, the yaw with the best score per seed.
        best_scores: [k] the best score per seed (max over yaws).
        seed_logits: [Y, k] float32 pre-sigmoid seed scores.
        yaws: [Y] the yaws searched (radians; yaws[0] = 0 = the object as given).
        applicable: [n] bool task mask.
        inference_ms: wall time of the whole ``predict`` call.
        timings: per-stage milliseconds (normals, encoders + seed FPS, knn, kernel, interpolate;
            downsample when the scene was down-sampled).
        task: the model's task.
        downsampled_to: points the network saw when ``max_points`` down-sampled the scene
            (:mod:`o2o_core.inference.dense`), else None.
    """

    heatmap: np.ndarray
    seed_index: np.ndarray
    seed_scores: np.ndarray
    best_yaw: np.ndarray
    best_scores: np.ndarray
    seed_logits: np.ndarray
    yaws: np.ndarray
    applicable: np.ndarray
    inference_ms: float
    timings: dict = field(default_factory=dict)
    task: str = ""
    downsampled_to: int | None = None


def weights_digest(model: torch.nn.Module) -> str:
    """16-hex-digit sha256 of a model's state dict (names, shapes, bytes)."""
    h = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        h.update(name.encode())
        h.update(str(tuple(tensor.shape)).encode())
        h.update(tensor.detach().cpu().contiguous().view(-1).view(torch.uint8).numpy().tobytes()
                 if tensor.numel() else b"")
    return h.hexdigest()[:16]


class Predictor:
    """Inference wrapper around one trained :class:`~o2o_core.models.AffordanceModel`.

    Args:
        model: the network (put in eval mode here).
        device: 'auto' | 'cpu' | 'cuda'.
        dtype: 'fp32' or 'bf16' (bf16: the encoders under bf16 autocast and the kernel MLP's
            hidden layers in bfloat16; the critic and the interpolation stay float32).
            On a CPU without native bf16 (``o2o_core.platform.cpu_features``) a 'bf16' request runs
            fp32 instead: ``dtype`` is then 'fp32', ``requested_dtype`` 'bf16', and
            ``dtype_warning`` says why (also issued once as a RuntimeWarning).
        model_id: digest of the weights (default: computed from the state dict).
        seed_chunk: seeds per GEMM block of the fast path.
        features: the CPU's features for that decision (default: this CPU's, detected
            once); tests pass a hand-built :class:`~o2o_core.platform.cpu_features.CpuFeatures`.
        emulated_bf16: run bf16 even where the CPU emulates it (slow; for accuracy checks
            of the bf16 path such as ``o2o_core.evaluation.bf16_check``).
        knn: 3-NN of the fast path: 'auto' (the native C kernels on CPU when they build, else
            the k-d tree; brute force on CUDA), 'native', 'kdtree', 'brute' (seed_scoring.py).
            'native' also fuses the kernel MLP's memory-bound steps (fast_kernel.py);
            'kdtree' and 'brute' are plain torch apart from the tree.
        calibration: a :class:`~o2o_core.inference.calibration.Calibration` applied to every
            published score, or None (the network's sigmoid); kept as ``self.calibration``.

    The fast path works on copies of the weights made here (BN folded): build a new
    Predictor after changing the model's weights.
    """

    def __init__(self, model, device: str = "auto", dtype: str = "fp32", model_id: str | None = None,
                 seed_chunk: int | None = None, knn: str = "auto", features=None,
                 emulated_bf16: bool = False, calibration=None):
        from o2o_core.inference.fast_kernel import DEFAULT_SEED_CHUNK, FastKernelScorer
        from o2o_core.inference.folding import fold_model_batchnorm
        from o2o_core.models.pointnet2 import use_inference_form

        if dtype not in DTYPES:
            raise ValueError(f"unknown dtype {dtype!r}; expected one of {', '.join(DTYPES)}")
        self.device = resolve_device(device)
        self.requested_dtype = dtype
        self.dtype, self.dtype_warning = dtype, None
        if self.device.type == "cpu" and not emulated_bf16:
            from o2o_core.platform.cpu_features import resolve_cpu_dtype

            self.dtype, self.dtype_warning = resolve_cpu_dtype(dtype, features)
            if self.dtype_warning:
                warnings.warn(self.dtype_warning, RuntimeWarning, stacklevel=2)
        self.model = model.to(self.device).eval()
        # BN folded everywhere, set abstractions in their inference form (fast path only)
        self.fast_model = use_inference_form(fold_model_batchnorm(self.model))
        self.task = model.task
        if calibration is not None and calibration.task and calibration.task != self.task:
            raise ValueError(f"the calibration is for a {calibration.task} model, not {self.task}")
        self.calibration = calibration
        from o2o_core.inference.seed_scoring import KNN_MODES, native_kernels

        if knn not in KNN_MODES:
            raise ValueError(f"knn must be one of {', '.join(KNN_MODES)}, got {knn!r}")
        self.knn = knn
        self.model_id = model_id or weights_digest(model)
        chunk = seed_chunk or (DEFAULT_SEED_CHUNK if self.device.type == "cpu" else 256)
        self.scorer = None
        if model.kernel_conv is not None:
            self.scorer = FastKernelScorer(model.kernel_conv, DTYPES[self.dtype], chunk,
                                           native_lib=native_kernels(knn, self.device)).to(self.device)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "auto", dtype: str = "fp32",
                        calibration="auto", **options) -> Predictor:
        """Load a checkpoint (``o2o_core.models.checkpoint``; never unpickles); ``options`` go to __init__.

        ``calibration``: 'auto' applies the sidecar ``<stem>.calibration.json`` beside the
        weights when there is one (CalibrationError when it was fitted for other weights);
        None: raw scores; or a Calibration.
        """
        from o2o_core.inference.calibration import find_calibration
        from o2o_core.models.checkpoint import load_checkpoint

        model, meta = load_checkpoint(path, device="cpu")
        if isinstance(calibration, str) and calibration == "auto":
            calibration = find_calibration(path, meta.get("weights_sha256"), model.task)
        digest = (meta.get("weights_sha256") or "")[:16] or None
        return cls(model, device=device, dtype=dtype, model_id=digest, calibration=calibration, **options)

    @classmethod
    def default(cls, task: str, device: str = "auto", dtype: str = "fp32", **options) -> Predictor:
        """The shipped weights ``o2o_core/weights/<task>.safetensors`` (FileNotFoundError if absent)."""
        from o2o_core.models.checkpoint import shipped_weights_path

        path = shipped_weights_path(task)
        if not path.is_file():
            raise FileNotFoundError(f"no shipped weights for task {path.stem!r}: {path} does not exist; "
                                    f"train one with `o2o train` and pass its checkpoint instead")
        return cls.from_checkpoint(path, device=device, dtype=dtype, **options)

    # ------------------------------------------------------------------ prediction
    def predict(self, scene_xyz, object_xyz, num_seeds: int | None = None, scene_normals=None,
                yaw_samples: int = 1, sensor_origin=(0.0, 0.0, 0.0), reference: bool = False,
                max_points: int | None = None) -> Prediction:
        """Whole-scene heatmap for the acting object (see the module docstring).

        Args:
            scene_xyz: [n, 3] scene scan, cambase (n >= 3).
            object_xyz: [m, 3] complete acting cloud, cambase orientation (position ignored).
            num_seeds: k FPS seeds (default: the preset's; at most n).
            scene_normals: [n, 3] or None (estimated, facing ``sensor_origin``; None there
                means "facing up").
            yaw_samples: Y yaws searched in one batched pass.
            reference: use the straightforward reference path (for checks and ``o2o bench``).
            max_points: above this many points the scene is down-sampled first and every
                point takes the value of its nearest sampled point
                (:mod:`o2o_core.inference.dense`); None: never.  ``heatmap``,
                ``applicable`` and ``seed_index`` always refer to the caller's n points.
        """
        if max_points is not None:
            res = self._predict_downsampled(scene_xyz, object_xyz, int(max_points), num_seeds=num_seeds,
                                            scene_normals=scene_normals, yaw_samples=yaw_samples,
                                            sensor_origin=sensor_origin, reference=reference)
            if res is not None:
                return res
        from o2o_core.inference.normals import estimate_normals
        from o2o_core.inference.parallel import default_workers
        from o2o_core.inference.seed_scoring import encode, fast_seed_logits, reference_seed_logits
        from o2o_core.inference.yaw import rotate_about_z, yaw_grid
        from o2o_core.ops import farthest_point_sample, idw_weights
        from o2o_core.tasks import task_masks

        start = time.perf_counter()
        timings: dict[str, float] = {}
        t_idw = self.model.preset.idw_t
        scene = as_cloud("scene_xyz", scene_xyz, min_points=t_idw)
        obj = as_cloud("object_xyz", object_xyz)
        n = scene.shape[0]
        k = min(positive_int("num_seeds", num_seeds if num_seeds is not None else self.model.preset.n_seeds), n)
        yaws = yaw_grid(positive_int("yaw_samples", yaw_samples))
        if scene_normals is None:
            normals = estimate_normals(scene, sensor_origin=sensor_origin)
        else:
            normals = as_normals("scene_normals", scene_normals, n)
        applicable, _ = task_masks(self.task, scene, normals)
        timings["normals_ms"] = 1e3 * (time.perf_counter() - start)

        dev = self.device
        with torch.inference_mode():
            t0 = time.perf_counter()
            scene_all = torch.from_numpy(scene).to(dev)
            ordered = self.model.preset.grouping == "ball"
            enc_rows = _encoder_rows(scene_all, self.model.preset.n_scene, ordered)     # [n'] or None
            scene_t = scene_all if enc_rows is None else scene_all[enc_rows]
            normals_t = torch.from_numpy(normals).to(dev)
            normals_t = normals_t if enc_rows is None else normals_t[enc_rows]
            obj_t = torch.from_numpy(obj).to(dev)
            obj_rows = _encoder_rows(obj_t, self.model.preset.n_object, ordered)
            obj_t = obj_t if obj_rows is None else obj_t[obj_rows]
            k = min(k, scene_t.shape[0])
            objects = rotate_about_z(obj_t, torch.from_numpy(yaws))
            net = self.model if reference else self.fast_model
            enc, seed_idx = encode(net, scene_t, normals_t, objects,
                                   side_task=lambda: farthest_point_sample(scene_t.unsqueeze(0), k)[0],
                                   workers=default_workers(dev),
                                   autocast_bf16=self.dtype == "bf16" and not reference)
            t2 = time.perf_counter()
            if reference:
                logits = reference_seed_logits(self.model, enc, seed_idx)
            else:
                logits = fast_seed_logits(self.fast_model, self.scorer, enc, seed_idx, timings, knn=self.knn)
            t3 = time.perf_counter()
            nn_idx, nn_w = idw_weights(scene_all.unsqueeze(0), scene_t[seed_idx].unsqueeze(0), t_idw)
            if enc_rows is not None:
                seed_idx = enc_rows[seed_idx]            # indices into the caller's scene
            full = (logits.float()[:, nn_idx[0]] * nn_w[0].unsqueeze(0)).sum(dim=-1)      # [Y, n]
            heat = self._published(full.max(dim=0).values)
            raw = torch.sigmoid(logits.float()).cpu().numpy()                           # [Y, k]
            probs = raw if self.calibration is None else self._published(logits.float())
            t4 = time.perf_counter()
        timings.update(encode_and_fps_ms=1e3 * (t2 - t0),
                       seed_scoring_ms=1e3 * (t3 - t2), interpolate_ms=1e3 * (t4 - t3))
        heat = np.where(applicable, heat, 0.0).astype(np.float32)
        best = raw.argmax(axis=0)
        return Prediction(
            heatmap=heat, seed_index=seed_idx.cpu().numpy().astype(np.int64),
            seed_scores=(probs[0] if len(yaws) == 1 else probs.T).astype(np.float32),
            best_yaw=yaws[best].astype(np.float32),
            best_scores=probs[best, np.arange(probs.shape[1])].astype(np.float32),
            seed_logits=logits.float().cpu().numpy(),
            yaws=yaws, applicable=applicable, inference_ms=1e3 * (time.perf_counter() - start),
            timings=timings, task=self.task)

    def _published(self, logits: torch.Tensor) -> np.ndarray:
        """The scores published for raw ``logits`` (any shape): calibrated probabilities
        (float32) with a calibration, else the network's sigmoid."""
        if self.calibration is None:
            return torch.sigmoid(logits).cpu().numpy()
        return self.calibration.apply(logits.double().cpu().numpy(), logits=True).astype(np.float32)

    def _predict_downsampled(self, scene_xyz, object_xyz, max_points: int, scene_normals=None,
                             **kwargs) -> Prediction | None:
        """:meth:`predict` on at most ``max_points`` points of the scene, every other point taking
        the value of its nearest sampled point; None where the scene has no more points than that.
        ``heatmap``, ``applicable`` and ``seed_index`` refer to the caller's n points."""
        from o2o_core.inference.dense import downsample_indices, nearest_sampled

        t0 = time.perf_counter()
        scene = as_cloud("scene_xyz", scene_xyz)
        rows = downsample_indices(scene, max_points)                    # [n'] or None
        if rows is None:
            return None
        normals = None if scene_normals is None else as_normals("scene_normals", scene_normals,
                                                                 scene.shape[0])[rows]
        down_ms = 1e3 * (time.perf_counter() - t0)
        res = self.predict(scene[rows], object_xyz, scene_normals=normals, **kwargs)
        t1 = time.perf_counter()
        nearest = nearest_sampled(scene[rows], scene)                   # [n] -> rows of the sample
        res.heatmap = res.heatmap[nearest]
        res.applicable = res.applicable[nearest]
        res.seed_index = rows[res.seed_index].astype(np.int64)
        res.downsampled_to = int(len(rows))
        res.timings["downsample_ms"] = down_ms + 1e3 * (time.perf_counter() - t1)
        res.inference_ms += res.timings["downsample_ms"]
        return res

    def suggest_poses(self, res: Prediction, scene_xyz, object_xyz, top_k: int = 5,
                      min_distance: float = 0.05, min_score: float = 0.0,
                      start_clearance: float | None = START_CLEARANCE, stats: dict | None = None,
                      smoothing: float = 0.0):
        """Best start poses from ``res`` (applicable seeds only, NMS by ``min_distance`` metres),
        never one whose start pose already intersects the scan (``start_clearance`` metres,
        None: no check; ``stats["start_collisions"]``: how many were skipped;
        :func:`~o2o_core.inference.poses.make_suggestions`).  ``smoothing`` > 0 (metres)
        ranks the seeds by the mean heatmap within that radius
        (:func:`~o2o_core.inference.poses.smoothed_scores`) instead of their own scores;
        the published scores stay their own.

        Returns a list of :class:`~o2o_core.inference.poses.PoseSuggestion`, best first.
        """
        from o2o_core.inference.poses import make_suggestions, smoothed_scores

        scene = as_cloud("scene_xyz", scene_xyz)
        obj = as_cloud("object_xyz", object_xyz)
        if scene.shape[0] != res.heatmap.shape[0]:
            raise ValueError(f"scene_xyz has {scene.shape[0]} points but the prediction has {res.heatmap.shape[0]}")
        keep = res.applicable[res.seed_index]
        cands = res.seed_index[keep]
        rank = smoothed_scores(scene, res.heatmap, scene[cands], float(smoothing)) if smoothing > 0 else None
        return make_suggestions(self.task, scene, obj, cands, res.best_scores[keep],
                                res.best_yaw[keep], top_k=positive_int("top_k", top_k, 0),
                                min_distance=float(min_distance), min_score=float(min_score),
                                start_clearance=None if start_clearance is None else float(start_clearance),
                                stats=stats, rank_score=rank)


def _encoder_rows(xyz: torch.Tensor, size: int, fps_order: bool = False) -> torch.Tensor | None:
    """Rows of ``xyz`` [N, 3] that the encoders see, in their order, or None for all as given.

    The encoders' ball radii and sample counts were trained at the preset's point count;
    feeding a denser cloud changes what every ball sees, so when N > ``size`` the Predictor
    encodes an evenly spread subset of the trained size (FPS from point 0, deterministic).

    ``fps_order`` (ball-grouped presets): the rows come in FPS order whatever the FPS
    backend (:func:`o2o_core.ops.farthest_point_order`), and a cloud of N <= ``size``
    points is reordered too (a permutation of all N).  A ball query takes the *first* points
    inside each ball in index order, so a cloud in a camera's raster order would fill every
    ball from its top rows; training scans are stored in FPS order, so this is the order the
    ball-grouped encoders were trained on.  kNN grouping takes the nearest points whatever
    their order, and its clouds go in as given (the shipped weights predict as they always
    did).
    """
    if xyz.shape[0] <= size and not fps_order:
        return None
    from o2o_core.ops import farthest_point_order, farthest_point_sample

    fps = farthest_point_order if fps_order else farthest_point_sample
    return fps(xyz.unsqueeze(0), min(size, xyz.shape[0]))[0]
