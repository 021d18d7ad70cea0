"""``o2o train --init WEIGHTS``: start a run from trained weights (fine-tuning), fresh optimiser.

    record = init_weights(model, "o2o_core/weights/placement.safetensors")   # checks, then loads
    # record = {"path": ..., "sha256": ..., "method": "ours", "preset": "small", "task": "placement"}

WEIGHTS is a checkpoint's ``.safetensors`` with its JSON sidecar (the shipped
``o2o_core/weights/<task>.safetensors``, a run's ``checkpoint.safetensors``), read with
:func:`o2o_core.models.checkpoint.load_checkpoint` (sha256 of the weights, the config in the
safetensors header, every tensor's shape and dtype checked there).  The weights must then be
of the run's method, task and preset (the whole preset: every size); anything else raises
:class:`~o2o_core.models.checkpoint.CheckpointError` (a ValueError) naming the difference, before
any training step.  Only the weights are taken: the optimiser, the learning-rate schedule
and the step start fresh.  The trainer records ``init`` and ``init_sha256`` in the run's
``train_config``.
"""

from __future__ import annotations

from pathlib import Path

import torch

from o2o_core.models.checkpoint import CheckpointError, load_checkpoint


def _preset_difference(have: dict, want: dict) -> str:
    keys = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
    return ", ".join(f"{k} {have.get(k)!r} vs {want.get(k)!r}" for k in keys[:4])


def init_weights(model: torch.nn.Module, path, expected_sha256: str | None = None) -> dict:
    """Check the weights file ``path`` against ``model`` (built with ``build_model``) and load it.

    ``expected_sha256``: the file must still have this sha256 (what the command checked).
    Returns the record of what was loaded (module doc).  CheckpointError on any mismatch.
    """
    path = Path(path)
    if path.suffix != ".safetensors":
        raise CheckpointError(f"--init needs a checkpoint's .safetensors weights file, got {path}")
    loaded, meta = load_checkpoint(path, device="cpu")
    config, sha256 = meta["config"], meta["weights_sha256"]
    if expected_sha256 is not None and sha256 != expected_sha256:
        raise CheckpointError(f"--init weights {path} changed since the run was configured (sha256 {sha256[:12]} "
                              f"now, {expected_sha256[:12]} before)")
    want = model.config
    for key in ("method", "task", "model_version"):
        if config.get(key) != want.get(key):
            raise CheckpointError(f"--init weights {path} are {key} {config.get(key)!r}; this run trains "
                                  f"{key} {want.get(key)!r}")
    # the rebuilt model's preset: fields a checkpoint predates (grouping) read as their defaults
    have_preset, want_preset = loaded.config.get("preset"), want.get("preset")
    if have_preset != want_preset:
        name = have_preset.get("name") if isinstance(have_preset, dict) else have_preset
        detail = _preset_difference(have_preset, want_preset) if isinstance(have_preset, dict) else ""
        raise CheckpointError(f"--init weights {path} are preset {name!r}; this run trains preset "
                              f"{want_preset.get('name')!r}" + (f" ({detail})" if detail else ""))
    model.load_state_dict(loaded.state_dict(), strict=True)     # same config: the same tensors
    preset_name = want_preset.get("name") if isinstance(want_preset, dict) else want_preset
    return {"path": str(path), "sha256": sha256, "method": want["method"], "preset": preset_name,
            "task": want["task"]}


def check_init_weights(path, method: str, preset: str, task: str) -> dict:
    """:func:`init_weights` on a throw-away model of (method, preset, task): fails before a
    run starts, and gives the record (with the sha256 the trainer checks again)."""
    from o2o_core.models import build_model

    return init_weights(build_model(method, preset, task), path)
