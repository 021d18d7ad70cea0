"""The training loop of ``o2o train`` (single process, or one DDP process of ``torchrun``).

Loss: binary cross-entropy on the critic's logit of each (scene, object, query point)
triple.  Optimiser: Adam (lr, weight decay), its rate set per step by
:mod:`o2o_core.training.schedule` (cosine over the step budget, or StepLR).  The weights
validated and saved are an exponential moving average of the trained ones
(:mod:`o2o_core.training.ema`, ``ema_decay`` 0: the last weights), their BatchNorm
statistics optionally recomputed over the last ``bn_recompute`` training batches first
(:mod:`o2o_core.training.batchnorm`).  Batches come from
:class:`~o2o_core.training.sampler.BalancedBatchSampler` (half positives, each class
drawn naturally or category-balanced, augmented negatives for placement/fitting), or with ``queries > 1`` from
:class:`~o2o_core.training.grouped_sampler.GroupedBatchSampler` (the same guarantees, Q
trials per scan, each scan and acting object encoded once), and are augmented by
:mod:`o2o_core.training.augment`.  ``amp='bf16'`` autocasts only where it pays: on a CPU
without native bf16 the run stays float32 and says so once.  Everything random is seeded
by ``config.seed`` and the step, so a resumed run trains on exactly the batches the
uninterrupted one would have.
"""

from __future__ import annotations

import copy
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from o2o_core.evaluation.metrics import binary_metrics, bootstrap_ap_se, roc_auc
from o2o_core.evaluation.scoring import (
    forward_batch,
    grouped_logits,
    model_input_sizes,
    score_trials,
)
from o2o_core.platform.provenance import source_revision
from o2o_core.training import distributed as dist_utils
from o2o_core.training.batchnorm import recompute_batchnorm
from o2o_core.training.config import TrainConfig
from o2o_core.training.ema import WeightAverage
from o2o_core.training.grouped_sampler import GroupedBatchSampler, scan_ids_of
from o2o_core.training.grouped_samples import GroupedSamples, collate_groups
from o2o_core.training.logger import TrainLogger
from o2o_core.training.sampler import BalancedBatchSampler
from o2o_core.training.samples import TrainingSamples
from o2o_core.training.schedule import build_scheduler
from o2o_core.training.state import load_run_state, save_run_checkpoint


def data_summary(dataset) -> dict:
    """Trials, positives and a digest of a dataset (stored with the checkpoint)."""
    labels = np.asarray(dataset.labels)
    summary = {"trials": int(len(labels)), "positives": int(labels.sum())}
    digest = getattr(dataset, "digest", None)
    if callable(digest):
        digest = digest()
    if digest is None:
        import hashlib
        h = hashlib.sha256(labels.astype(np.uint8).tobytes())
        h.update("\n".join(map(str, np.asarray(dataset.scene_categories))).encode())
        digest = h.hexdigest()[:16]
    summary["digest"] = str(digest)
    return summary


def hardware_summary(device: torch.device) -> dict:
    """Where the run trained (reported in docs/RESULTS.md and PERFORMANCE.md)."""
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else platform.processor() or platform.machine()
    return {"device": str(device), "device_name": name, "torch": torch.__version__,
            "threads": torch.get_num_threads()}


def effective_amp(amp: str, device: torch.device, features=None) -> tuple[str, str | None]:
    """The autocast mode a run really uses: (``none`` | ``bf16``, warning or None).

    On a CPU, bf16 only where the CPU has native bf16 (AMX / AVX512-BF16; elsewhere it is
    emulated and several times slower): ``('none', message)`` otherwise.  ``features``
    (a :class:`~o2o_core.platform.cpu_features.CpuFeatures`) simulates another CPU in tests.
    """
    if amp != "bf16" or device.type != "cpu":
        return amp, None
    from o2o_core.platform.cpu_features import resolve_cpu_dtype

    dtype, warning = resolve_cpu_dtype("bf16", features)
    return ("bf16" if dtype == "bf16" else "none"), warning


def batch_pipeline(config: TrainConfig, train_data, scene_points, object_points, start_step: int = 0,
                   rank: int = 0, world_size: int = 1):
    """(batch sampler, dataset indexed by its items, collate_fn or None, forward(net, batch, device) -> logits [B]).

    ``config.queries == 1``: one query per sample (BalancedBatchSampler, TrainingSamples,
    the default collation).  ``queries > 1``: grouped batches of ``batch_size / queries``
    scans (GroupedBatchSampler, GroupedSamples, collate_groups, grouped_logits).
    """
    labels = np.asarray(train_data.labels)
    common = dict(seed=config.seed, augmented_negatives=config.augmented_negatives,
                  pool_weights=config.sampler, start_step=start_step, rank=rank,
                  world_size=world_size)
    if config.queries > 1:
        scan_ids = scan_ids_of(train_data)
        sampler = GroupedBatchSampler(labels, train_data.scene_categories, scan_ids,
                                      config.batch_size // config.queries, config.queries, config.steps, **common)
        return (sampler, GroupedSamples(train_data, scan_ids, scene_points, object_points, config.augment),
                collate_groups, grouped_logits)
    sampler = BalancedBatchSampler(labels, train_data.scene_categories, config.batch_size, config.steps, **common)
    samples = TrainingSamples(train_data, np.flatnonzero(labels == 0), scene_points, object_points, config.augment)
    return sampler, samples, None, forward_batch


def scored_model(live: torch.nn.Module, ema: WeightAverage | None, config: TrainConfig, sampler, samples,
                 collate, forward, step: int, device: torch.device) -> torch.nn.Module:
    """The model that validation scores and the checkpoint holds after ``step`` steps.

    The moving average's model (``ema``) or the live one; with ``config.bn_recompute`` N a
    copy of it whose BatchNorm statistics are recomputed over the global batches of the
    last N trained steps (``sampler.batch``, a pure function of the step, so a resumed run
    recomputes the same statistics).
    """
    model = live if ema is None else ema.module
    if not config.bn_recompute:
        return model
    model = copy.deepcopy(model)
    collate = collate or torch.utils.data.default_collate
    batches = (collate([samples[item] for item in sampler.batch(s)])
               for s in range(max(0, step - config.bn_recompute), step))
    recompute_batchnorm(model, batches, forward, device)
    return model.eval()


def recompute_checkpoint_batchnorm(checkpoint, train_data, batches: int, out_stem,
                                   device: str = "cpu") -> Path:
    """The checkpoint ``--bn-recompute batches`` would have saved at ``checkpoint``'s step.

    Recomputing BatchNorm statistics never changes training (it acts on a copy of the saved
    weights, :func:`scored_model`), and the batches of a step are a pure function of the
    run's seed and the step, so this is exact: the saved weights (the moving average, or
    the last weights), their BatchNorm statistics averaged over the global batches of the
    ``batches`` steps before the checkpoint's.  It lets an A/B judge the flag on runs that
    trained without it.

    Args:
        checkpoint: an ``o2o train`` checkpoint (path or stem) of a single-process run,
            without recomputed statistics.
        train_data: that run's training split (its digest must be the checkpoint's).
        batches: N >= 1.
        out_stem: where the new checkpoint goes (``.safetensors`` + ``.json``); its
            ``extra`` is the old one with ``bn_recomputed_batches`` N.
        device: where to run the N forward passes.

    Returns:
        The new weights' path.  ValueError when the run cannot be reproduced.
    """
    import dataclasses

    from o2o_core.models.checkpoint import load_checkpoint, save_checkpoint

    if int(batches) < 1:
        raise ValueError(f"batches must be >= 1, got {batches}")
    model, meta = load_checkpoint(checkpoint, device)
    extra = dict(meta.get("extra") or {})
    if "train_config" not in extra or "step" not in extra:
        raise ValueError(f"{checkpoint} is not a checkpoint of o2o train (no train_config or step)")
    if extra.get("bn_recomputed_batches"):
        raise ValueError(f"{checkpoint} already holds statistics recomputed over "
                         f"{extra['bn_recomputed_batches']} batches")
    if int(extra.get("world_size", 1)) != 1:
        raise ValueError(f"{checkpoint} was trained by {extra['world_size']} processes; its batches are not "
                         f"reproduced here")
    digest = data_summary(train_data)["digest"]
    if digest != extra.get("data_digest"):
        raise ValueError(f"the training data's digest {digest} is not the checkpoint's "
                         f"{extra.get('data_digest')}: not the split {checkpoint} trained on")
    config = dataclasses.replace(TrainConfig.from_dict(extra["train_config"]), bn_recompute=int(batches))
    default_n, default_m = model_input_sizes(model)
    sampler, samples, collate, forward = batch_pipeline(config, train_data, config.scene_points or default_n,
                                                        config.object_points or default_m)
    scored = scored_model(model, None, config, sampler, samples, collate, forward, int(extra["step"]),
                          torch.device(device))
    extra.update(bn_recomputed_batches=int(batches), train_config=config.to_dict())
    weights, _ = save_checkpoint(out_stem, scored, extra)
    return weights


#: Bootstrap resamples of the validation trials behind each logged ``val_ap_se``.
VAL_BOOTSTRAP_DRAWS = 200


def validation_indices(val_size: int | None, count: int, seed: int) -> np.ndarray | None:
    """The validation trials scored at every validation [k] (sorted), None for no validation.

    ``val_size`` None: all ``count`` trials; N > 0: a fixed subset of min(N, count), drawn
    once from ``default_rng([seed, 7])``; 0 (or an empty split): None.
    """
    if not count or val_size == 0:
        return None
    if val_size is None or val_size >= count:
        return np.arange(count)
    rng = np.random.default_rng([seed, 7])
    return np.sort(rng.permutation(count)[:val_size])


def _validate(model, val_data, indices, config, device, scene_points, object_points) -> dict:
    result = score_trials(model, val_data, indices, batch_size=config.batch_size, device=device,
                          scene_points=scene_points, object_points=object_points, seed=config.seed)
    if not len(result["labels"]):
        return {}
    metrics = binary_metrics(result["scores"], result["labels"])
    logits, labels = torch.from_numpy(result["logits"]), torch.from_numpy(result["labels"]).double()
    loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, labels).item()
    se = bootstrap_ap_se(result["scores"], result["labels"], draws=VAL_BOOTSTRAP_DRAWS, seed=config.seed)
    return {"val_loss": loss, "val_accuracy": metrics["accuracy"], "val_ap": metrics["ap"],
            "val_f_score": metrics["f_score"], "val_ap_se": se,
            "val_auc": roc_auc(result["scores"], result["labels"])}


def train(config: TrainConfig, train_data, run_dir: str | Path, val_data=None,
          resume: bool = False, progress: bool = True, tensorboard: bool = True) -> dict:
    """Train one model; writes checkpoints and logs into ``run_dir``.

    Args:
        config: hyper-parameters (:class:`TrainConfig`).
        train_data: :class:`o2o_core.data.TrialDataset` of the training split (``labels``,
            ``scene_categories``, ``ds[i]``).
        run_dir: output directory (created).
        val_data: optional reader for validation (loss, accuracy, AP, its bootstrap standard
            error ``val_ap_se`` and F-score in the log): all its trials, or the seeded subset
            of ``config.val_size``.
        resume: continue from ``run_dir``'s last checkpoint up to ``config.steps``.
        progress: show a tqdm bar (main process only).
        tensorboard: also write TensorBoard scalars.

    Returns:
        dict(step, train_seconds, samples_per_s, checkpoint, val) of the finished run.
    """
    from o2o_core.models import build_model

    info = dist_utils.init_distributed(config.device)
    try:
        return _train(config, train_data, Path(run_dir), val_data, resume, progress, tensorboard,
                      info, build_model)
    finally:
        dist_utils.shutdown(info)


def _train(config, train_data, run_dir, val_data, resume, progress, tensorboard, info, build_model):
    if len(train_data) == 0:
        raise ValueError("the training data holds no trial")
    if config.threads:
        torch.set_num_threads(config.threads)
    device = info.device
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(config.seed)
    model = build_model(config.method, config.preset, config.task)
    if config.init and not resume:            # --init: trained weights, fresh optimiser below
        from o2o_core.training.init_weights import init_weights
        init_weights(model, config.init, config.init_sha256)
    model = model.to(device)
    # foreach: a few multi-tensor ops per step instead of ~10 per parameter tensor; the same
    # arithmetic, bit-identical to the per-tensor loop (tests/core/test_train_step_exact.py)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay, foreach=True)
    scheduler = build_scheduler(optimizer, config)
    ema = WeightAverage(model, config.ema_decay) if config.ema_decay > 0 else None
    start_step, train_seconds = 0, 0.0
    if resume:
        restored = load_run_state(run_dir, model, optimizer, scheduler, device, ema=ema)
        start_step, train_seconds = restored["step"], restored["train_seconds"]
    default_n, default_m = model_input_sizes(model)
    scene_points = config.scene_points or default_n
    object_points = config.object_points or default_m

    amp, amp_warning = effective_amp(config.amp, device)
    if amp_warning and info.is_main:
        print(f"warning: {amp_warning}", file=sys.stderr, flush=True)
    sampler, samples, collate, forward = batch_pipeline(config, train_data, scene_points, object_points,
                                                        start_step, info.rank, info.world_size)
    loader = torch.utils.data.DataLoader(samples, batch_sampler=sampler, num_workers=config.num_workers,
                                         pin_memory=device.type == "cuda", collate_fn=collate)
    net = dist_utils.wrap_model(model, info)
    val_indices = None if val_data is None else validation_indices(config.val_size, len(val_data), config.seed)

    summary = data_summary(train_data)
    extra_base = {"train_config": config.to_dict(), "data": summary, "data_digest": summary["digest"],
                  "hardware": hardware_summary(device), "world_size": info.world_size, "amp_used": amp,
                  "source": source_revision(), "weights": config.weights_kind,
                  "bn_recomputed_batches": config.bn_recompute}
    logger = TrainLogger(run_dir, start_step, enabled=info.is_main, tensorboard=tensorboard)
    bar = None
    if progress and info.is_main:
        from tqdm import tqdm
        bar = tqdm(total=config.steps, initial=start_step, unit="step",
                   desc=f"train {config.task}/{config.method}", dynamic_ncols=True)

    criterion = torch.nn.BCEWithLogitsLoss()
    window_loss, window_correct, window_count, window_seconds = 0.0, 0.0, 0, 0.0
    rates: list[float] = []
    last_val: dict = {}
    step = start_step
    tick = time.perf_counter()
    try:
        net.train()
        for step, batch in enumerate(loader, start=start_step):
            torch.manual_seed(hash((config.seed, step, info.rank)) & 0x7FFFFFFF)
            label = batch["label"].to(device).reshape(-1)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp == "bf16"):
                logits = forward(net, batch, device)
            loss = criterion(logits.float(), label)
            if not torch.isfinite(loss):
                raise RuntimeError(f"loss became {loss.item()} at step {step}; lower --lr or check the data")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            if ema is not None:
                ema.update()
            done = step + 1
            correct = ((logits.detach() > 0).float() == label).float().mean()
            stats = dist_utils.all_reduce_mean(torch.stack([loss.detach(), correct]).cpu(), info)
            now = time.perf_counter()
            window_seconds += now - tick
            train_seconds += now - tick
            window_loss += float(stats[0])
            window_correct += float(stats[1])
            window_count += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{float(stats[0]):.3f}", acc=f"{float(stats[1]):.2f}")
            is_last = done == config.steps
            row = {}
            if (config.log_every and done % config.log_every == 0) or is_last:
                rate = window_count * config.batch_size / max(window_seconds, 1e-9)
                rates.append(rate)
                row = {"wall_s": train_seconds, "lr": optimizer.param_groups[0]["lr"],
                       "loss": window_loss / window_count, "accuracy": window_correct / window_count,
                       "samples_per_s": rate}
                window_loss, window_correct, window_count, window_seconds = 0.0, 0.0, 0, 0.0
            scored = None                     # the validated and saved model, built once per step (main process)
            if val_indices is not None and ((config.val_every and done % config.val_every == 0) or is_last):
                if info.is_main:
                    scored = scored_model(dist_utils.unwrap(net), ema, config, sampler, samples, collate, forward,
                                          done, device)
                    last_val = _validate(scored, val_data, val_indices, config, device,
                                         scene_points, object_points)
                    row.update(last_val)
                    if bar is not None and last_val:
                        bar.write(f"step {done}: val loss {last_val['val_loss']:.4f} "
                                  f"acc {last_val['val_accuracy']:.3f} AP {last_val['val_ap']:.3f} "
                                  f"+- {last_val['val_ap_se']:.3f}")
                dist_utils.barrier(info)
            if row:
                logger.log(done, **row)
            if (config.checkpoint_every and done % config.checkpoint_every == 0) or is_last:
                if info.is_main:
                    if scored is None:
                        scored = scored_model(dist_utils.unwrap(net), ema, config, sampler, samples, collate,
                                              forward, done, device)
                    save_run_checkpoint(run_dir, dist_utils.unwrap(net), optimizer, scheduler, done,
                                        {**extra_base, "train_seconds": train_seconds, "val": last_val},
                                        weights=scored, ema=ema)
                dist_utils.barrier(info)
            tick = time.perf_counter()
    finally:
        if bar is not None:
            bar.close()
        logger.close()
    finished = max(step + 1, start_step) if len(sampler) else start_step
    return {"step": finished, "train_seconds": train_seconds,
            "samples_per_s": float(np.median(rates)) if rates else math.nan,
            "checkpoint": str(run_dir / "checkpoint.safetensors"), "val": last_val,
            "hardware": extra_base["hardware"]}
