"""Scoring FPS seeds of one scene for Y yaws of the acting object: fast path and reference.

Both take the same :class:`Encodings` (the scene encoder runs once; the object branch
runs once on a batch of Y rotated clouds) and return seed logits [Y, k]:

- :func:`fast_seed_logits`: exact 3-NN of the Y·k·m kernel points block by block (the
  grouped local search in C on CPU, kernel_knn.py, or one k-d tree per scene; chunked
  brute force on CUDA; three_nn.py) inside
  :class:`FastKernelScorer` (folded BN, split first layer, chunked GEMMs, worker threads).
- :func:`reference_seed_logits`: the straightforward computation: brute-force 3-NN over
  all pairs, eq.-1 interpolation of the full scene features, concatenation with the
  object features and the model's own Conv_object module (full first layer, unfolded
  BN), fp32.

Methods without a kernel convolution (``ablated``, ``b-3branch``) use the model's own
``score`` in both.  Frames: the network's centred cambase (scene box centre at 0).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch

from o2o_core.inference.fast_kernel import block_queries
from o2o_core.inference.kernel_knn import KernelNN, median_cut_groups
from o2o_core.inference.parallel import default_workers, run_tasks
from o2o_core.inference.three_nn import KdTreeNN, idw_from_distances, three_nn_brute


@dataclass
class Encodings:
    """Per-scene network encodings (batch 1 scene, Y object yaws).

    Attributes:
        scene_xyz: [n, 3] raw cambase scene.
        centred: [n, 3] scene minus its box centre (the network's frame).
        scene_feats: [n, f_s] F_S.
        objects: [Y, m, 3] rotated acting clouds (cambase orientation, any position).
        object_feats: [Y, m', f_o] F_O;  object_global: [Y, f_g] F_g.
        kernel_base: [Y, m', 3] box-centred kernel points plus the task offset r_T(O).
    """

    scene_xyz: torch.Tensor
    centred: torch.Tensor
    scene_feats: torch.Tensor
    objects: torch.Tensor
    object_feats: torch.Tensor
    object_global: torch.Tensor
    kernel_base: torch.Tensor

    def yaw(self, y: int) -> Encodings:
        """The encodings of yaw ``y`` alone (Y = 1)."""
        pick = slice(y, y + 1)
        return Encodings(self.scene_xyz, self.centred, self.scene_feats, self.objects[pick],
                         self.object_feats[pick], self.object_global[pick], self.kernel_base[pick])


def encode(model, scene_xyz: torch.Tensor, scene_normals: torch.Tensor | None,
           objects: torch.Tensor, side_task=None, workers: int = 1,
           autocast_bf16: bool = False) -> tuple[Encodings, object]:
    """Run Enc_scene once on scene [n, 3] and Enc_object on the batch objects [Y, m, 3].

    The scene encoder, the object encoder (on ``workers`` chunks of the Y yaws, so a yaw
    search keeps every thread busy) and ``side_task()``, if given (e.g. the FPS of the
    seeds), run as separate tasks on ``workers`` threads (parallel.py).  Returns the
    encodings and ``side_task``'s result.  ``autocast_bf16`` runs both encoders under
    bf16 autocast (the Predictor's bf16 mode, CPU); their features come back float32.
    """
    normals = scene_normals.unsqueeze(0) if scene_normals is not None else None
    device_type = scene_xyz.device.type

    def autocast():      # autocast is thread-local: entered inside each worker task
        return torch.autocast(device_type, dtype=torch.bfloat16, enabled=autocast_bf16)

    def scene_task():
        with autocast():
            return model.encode_scene(scene_xyz.unsqueeze(0), normals)[0].float()

    def object_task(rows):
        def run():
            with autocast():
                feats, glob = model.encode_object(objects[rows])
            return feats.float(), glob.float()
        return run

    chunks = torch.arange(objects.shape[0]).tensor_split(max(1, min(int(workers), objects.shape[0])))
    tasks = [scene_task] + [object_task(rows) for rows in chunks]
    if side_task is not None:
        tasks.append(side_task)
    done = run_tasks(tasks, workers)
    scene_feats, encoded = done[0], done[1:1 + len(chunks)]
    side = done[-1] if side_task is not None else None
    object_feats = torch.cat([feats for feats, _ in encoded])
    object_global = torch.cat([glob for _, glob in encoded])
    base = model.kernel_points(objects) + model.object_offset(objects).unsqueeze(1)
    centred = scene_xyz - model.scene_center(scene_xyz.unsqueeze(0))[0]
    return Encodings(scene_xyz, centred, scene_feats, objects, object_feats, object_global, base), side


def kernel_queries(enc: Encodings, seed_idx: torch.Tensor) -> torch.Tensor:
    """Kernel points of every yaw at every seed: [Y, k, m', 3] (centred frame)."""
    seeds = enc.centred[seed_idx]                                        # [k, 3]
    return enc.kernel_base.unsqueeze(1) + seeds.view(1, -1, 1, 3)


def critic_logits(model, enc: Encodings, seed_idx: torch.Tensor, pooled: torch.Tensor) -> torch.Tensor:
    """Dec_critic on [F_S(p), F_g, Conv_object]: pooled [Y, k, H] -> logits [Y, k]."""
    y_count, k = pooled.shape[:2]
    parts = [enc.scene_feats[seed_idx].unsqueeze(0).expand(y_count, k, -1),
             enc.object_global.unsqueeze(1).expand(y_count, k, -1), pooled.to(enc.scene_feats.dtype)]
    return model.critic(torch.cat(parts, dim=-1))


def _model_score(model, enc: Encodings, seed_idx: torch.Tensor) -> torch.Tensor:
    """The model's own ``score`` per yaw (methods without Conv_object): [Y, k]."""
    rows = []
    for y in range(enc.objects.shape[0]):
        rows.append(model.score(enc.scene_xyz.unsqueeze(0), enc.scene_feats.unsqueeze(0),
                                enc.objects[y:y + 1], enc.object_feats[y:y + 1],
                                enc.object_global[y:y + 1], seed_idx.unsqueeze(0))[0])
    return torch.stack(rows)


KNN_MODES = ("auto", "native", "kdtree", "brute")


def native_kernels(knn: str, device: torch.device):
    """The compiled kernels when ``knn`` asks for (or 'auto' allows) the native search, else None."""
    if device.type != "cpu" or knn not in ("auto", "native"):
        return None
    from o2o_core import native

    return native.load(required=knn == "native")


def fast_seed_logits(model, scorer, enc: Encodings, seed_idx: torch.Tensor,
                     timings: dict | None = None, knn: str = "auto") -> torch.Tensor:
    """Seed logits [Y, k] by the fast exact path; adds ``knn_ms``/``kernel_ms`` to ``timings``.

    ``knn`` picks the exact 3-NN of the Y·k·m kernel points (all give the same neighbours):

    - 'native' (CPU): the grouped local search in C (kernel_knn.py), per block of seeds
      inside the worker threads;
    - 'kdtree' (CPU): one k-d tree per scene proposes candidates for all kernel points in
      one multi-threaded call; each block re-ranks its own;
    - 'brute': chunked brute force per block (the CUDA path; forces it on a CPU for checks);
    - 'auto': native on CPU when the C kernels build (else kdtree), brute on CUDA.

    ``knn_ms`` is the time of the neighbour search: the candidate call (kdtree), or the
    worker threads' search time summed and divided by the number of workers (native);
    the rest of the seed scoring counts as ``kernel_ms``.
    """
    if knn not in KNN_MODES:
        raise ValueError(f"knn must be one of {', '.join(KNN_MODES)}, got {knn!r}")
    device = enc.centred.device
    if knn in ("kdtree", "native") and device.type != "cpu":
        raise ValueError(f"the {knn} 3-NN runs on CPU only; use knn='brute' or 'auto' on CUDA")
    if model.kernel_conv is None:
        return _model_score(model, enc, seed_idx)
    t = model.preset.idw_t
    t0 = time.perf_counter()
    knn_seconds: list[float] = []
    kernel_base = enc.kernel_base
    object_half = scorer.object_half(enc.object_feats)
    lib = native_kernels(knn, device)
    if lib is not None:
        workers = torch.get_num_threads()
        # Group the kernel points once (yaws turn the cloud rigidly, so one grouping fits
        # all); the max-pool over kernel points does not care about their order.
        order, starts = median_cut_groups(kernel_base[0].numpy())
        perm = torch.from_numpy(order)
        kernel_base, object_half = kernel_base[:, perm], object_half[:, perm]
        search = KernelNN(enc.centred, t, lib)

        def neighbours(base, seeds, y, rows):
            tick = time.perf_counter()
            idx, w = search.query(base, starts, seeds, weights=True)      # eq.-1 weights from C
            knn_seconds.append((time.perf_counter() - tick) / workers)
            return idx, w
    elif knn in ("auto", "kdtree") and device.type == "cpu":
        tree = KdTreeNN(enc.centred, t)
        workers = torch.get_num_threads()
        cand = tree.candidates(kernel_queries(enc, seed_idx).reshape(-1, 3))      # one parallel call
        cand = cand.view(*enc.kernel_base.shape[:1], seed_idx.shape[0], -1, cand.shape[-1])
        knn_seconds.append(time.perf_counter() - t0)

        def neighbours(base, seeds, y, rows):
            queries = block_queries(base, seeds)
            idx, dist = tree.rerank(queries, cand[y, rows].reshape(queries.shape[0], -1))
            return idx, idw_from_distances(dist)
    else:
        workers = default_workers(device)

        def neighbours(base, seeds, y, rows):
            idx, dist = three_nn_brute(block_queries(base, seeds), enc.centred, t)
            return idx, idw_from_distances(dist)
    pooled = scorer.pooled(scorer.scene_half(enc.scene_feats), object_half,
                           kernel_base, enc.centred[seed_idx], neighbours, workers=workers)
    logits = critic_logits(model, enc, seed_idx, pooled)
    if timings is not None:
        spent = 1e3 * (time.perf_counter() - t0)
        knn_ms = 1e3 * sum(knn_seconds)
        timings["knn_ms"] = timings.get("knn_ms", 0.0) + knn_ms
        timings["kernel_ms"] = timings.get("kernel_ms", 0.0) + spent - knn_ms
    return logits


def reference_seed_logits(model, enc: Encodings, seed_idx: torch.Tensor, seed_chunk: int = 8) -> torch.Tensor:
    """Seed logits [Y, k] by the straightforward path (see module docstring), chunked over seeds."""
    if model.kernel_conv is None:
        return _model_score(model, enc, seed_idx)
    t = model.preset.idw_t
    rows = []
    for y in range(enc.objects.shape[0]):
        one = enc.yaw(y)
        pooled = []
        for s in range(0, seed_idx.shape[0], seed_chunk):
            queries = kernel_queries(one, seed_idx[s:s + seed_chunk])[0]         # [c, m, 3]
            c, m = queries.shape[:2]
            idx, dist = three_nn_brute(queries.reshape(-1, 3), enc.centred, t)
            w = idw_from_distances(dist)
            at_kernel = (enc.scene_feats[idx] * w.unsqueeze(-1)).sum(dim=1)      # [c*m, f_s]
            pooled.append(model.kernel_conv(at_kernel.view(1, c, m, -1), one.object_feats)[0])
        rows.append(critic_logits(model, one, seed_idx, torch.cat(pooled).unsqueeze(0))[0])
    return torch.stack(rows)
