"""A run directory's checkpoints and the state that ``--resume`` continues from.

Layout of ``RUN/``:

* ``checkpoint.safetensors`` + ``checkpoint.json``: the latest weights (the checkpoint format's
  :func:`o2o_core.models.checkpoint.save_checkpoint`; what ``o2o eval`` and ``Predictor`` load).
* ``checkpoints/step-NNNNNNN.safetensors`` + ``.json``: every periodic checkpoint (learning curves).
* ``train_state.pt``: optimizer and LR-scheduler state and the step, written after the
  weights; the live model's weights (``model``) where the checkpoint holds other weights
  (the moving average, recomputed BatchNorm statistics), and the moving average's state
  (``ema``, :class:`~o2o_core.training.ema.WeightAverage`) where the run keeps one.  Holds
  only tensors and plain numbers and is read with ``weights_only=True`` (no arbitrary
  unpickling).  A state without ``model`` (a run from before) resumes from the checkpoint's
  weights, which were then the live ones.
* ``log.csv``, ``tb/``: logs (training/logger.py).

Writes go to temporary names first and are renamed into place, so a run killed while
saving keeps its previous complete checkpoint.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import torch

CHECKPOINT_STEM = "checkpoint"
STATE_FILE = "train_state.pt"
HISTORY_DIR = "checkpoints"


def checkpoint_path(run_dir: str | Path) -> Path:
    """``RUN/checkpoint.safetensors``."""
    return Path(run_dir) / f"{CHECKPOINT_STEM}.safetensors"


def save_run_checkpoint(run_dir: str | Path, model: torch.nn.Module, optimizer, scheduler,
                        step: int, extra: dict, keep_history: bool = True,
                        weights: torch.nn.Module | None = None, ema=None) -> Path:
    """Write weights (+ history copy) and the resume state for ``step``; returns the weights path.

    ``model`` is the live model the optimiser trains; ``weights`` the model whose weights the
    checkpoint holds (None: ``model``; else ``model``'s own go into ``train_state.pt``);
    ``ema`` the run's :class:`~o2o_core.training.ema.WeightAverage` or None.
    """
    from o2o_core.models.checkpoint import save_checkpoint

    run_dir = Path(run_dir)
    tmp_stem = run_dir / f".tmp-{CHECKPOINT_STEM}"
    save_checkpoint(str(tmp_stem), model if weights is None else weights, {**extra, "step": int(step)})
    final = run_dir / CHECKPOINT_STEM
    for suffix in (".safetensors", ".json"):
        os.replace(f"{tmp_stem}{suffix}", f"{final}{suffix}")
    if keep_history:
        history = run_dir / HISTORY_DIR
        history.mkdir(exist_ok=True)
        for suffix in (".safetensors", ".json"):
            shutil.copyfile(f"{final}{suffix}", history / f"step-{int(step):07d}{suffix}")
    tmp_state = run_dir / f".tmp-{STATE_FILE}"
    state = {"step": int(step), "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
             "train_seconds": float(extra.get("train_seconds", 0.0))}
    if weights is not None and weights is not model:
        state["model"] = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    if ema is not None:
        state["ema"] = ema.state_dict()
    torch.save(state, tmp_state)
    os.replace(tmp_state, run_dir / STATE_FILE)
    return checkpoint_path(run_dir)


def load_run_state(run_dir: str | Path, model: torch.nn.Module, optimizer, scheduler,
                   device: torch.device, ema=None) -> dict:
    """Restore weights, optimizer, scheduler (and ``ema``, a
    :class:`~o2o_core.training.ema.WeightAverage`) of ``run_dir`` into the given objects.

    Returns:
        dict(step, train_seconds, meta) of the checkpoint.

    Raises:
        FileNotFoundError: nothing to resume.
        ValueError: the checkpoint is of another method/task, or weights and state disagree.
    """
    from o2o_core.models.checkpoint import load_checkpoint

    run_dir = Path(run_dir)
    weights, state_file = checkpoint_path(run_dir), run_dir / STATE_FILE
    if not weights.exists() or not state_file.exists():
        raise FileNotFoundError(f"--resume: no checkpoint to resume in {run_dir} "
                                f"(needs {weights.name} and {STATE_FILE})")
    loaded, meta = load_checkpoint(str(weights), device="cpu")
    try:
        model.load_state_dict(loaded.state_dict())
    except RuntimeError as exc:
        raise ValueError(f"--resume: {weights} does not match this run's model "
                         f"(method/preset/task changed?): {str(exc).splitlines()[0]}") from None
    state = torch.load(state_file, map_location=device, weights_only=True)
    step = int(state["step"])
    meta_step = _meta_step(meta)
    if meta_step is not None and meta_step != step:
        raise ValueError(f"--resume: {weights.name} is of step {meta_step} but {STATE_FILE} of step {step}")
    if "model" in state:                    # the checkpoint holds the average: the live weights are here
        model.load_state_dict(state["model"])
    if ema is not None:
        if "ema" not in state:
            raise ValueError(f"--resume: {STATE_FILE} holds no weight average (the run was trained without "
                             "one); resume it with --ema-decay 0")
        ema.load_state_dict(state["ema"])
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    return {"step": step, "train_seconds": float(state.get("train_seconds", 0.0)), "meta": meta}


def _meta_step(meta: dict) -> int | None:
    for where in (meta, meta.get("extra") if isinstance(meta.get("extra"), dict) else {}):
        if isinstance(where.get("step"), int):
            return where["step"]
    return None
