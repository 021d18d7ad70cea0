"""``o2o train --init WEIGHTS``: start a run from trained weights (fine-tuning), fresh optimiser.

    record = init_weights(model, "o2o_core/weights/placement.safetensors")   # checks, then loads
    # record = {"path": ..., "sha256": ..., "method": "ours", "preset": "small", "task": "placement"}

WEIGHTS is a checkpoint's ``.safetensors`` (the shipped ``o2o_core/weights/<task>.safetensors``,
a run's ``checkpoint.safetensors``): its JSON sidecar, when present, is verified as
:func:`o2o_core.checkpoint.read_checkpoint_meta` does (sha256 of the weights); without one
the model config in the safetensors header is used.  The weights must be of the run's
method, task and preset (the whole preset: every size), and every tensor must have the
shape and dtype the model has; anything else raises
:class:`~o2o_core.checkpoint.CheckpointError` (a ValueError) naming the difference, before
any training step.  Only the weights are taken: the optimiser, the learning-rate schedule
and the step start fresh.  The trainer records ``init`` and ``init_sha256`` in the run's
``train_config``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

from o2o_core.checkpoint import CheckpointError, read_checkpoint_meta


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _read(path: Path) -> tuple[dict, dict]:
    """(model config, state dict on the CPU) of a weights file."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file, safe_open

    if path.suffix != ".safetensors":
        raise CheckpointError(f"--init needs a .safetensors weights file, got {path}")
    if not path.is_file():
        raise CheckpointError(f"--init weights {path} not found")
    try:
        with safe_open(str(path), framework="pt") as fh:
            header = fh.metadata() or {}
        state = load_file(str(path), device="cpu")
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"--init weights {path} are not a readable safetensors file: {exc}") from None
    if path.with_suffix(".json").is_file():
        config = read_checkpoint_meta(path)["config"]       # sha256 of the weights checked
        if header.get("config") is not None and json.loads(header["config"]) != config:
            raise CheckpointError(f"the config in {path.name} differs from {path.with_suffix('.json').name}")
    elif header.get("config") is not None:
        config = json.loads(header["config"])
    else:
        raise CheckpointError(f"--init weights {path} carry no model config (neither a .json sidecar nor "
                              "safetensors metadata); save them with o2o_core.checkpoint.save_checkpoint")
    return config, state


def _preset_difference(have: dict, want: dict) -> str:
    keys = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
    return ", ".join(f"{k} {have.get(k)!r} vs {want.get(k)!r}" for k in keys[:4])


def init_weights(model: torch.nn.Module, path, expected_sha256: str | None = None) -> dict:
    """Check the weights file ``path`` against ``model`` (built with ``build_model``) and load it.

    ``expected_sha256``: the file must still have this sha256 (what the command checked).
    Returns the record of what was loaded (module doc).  CheckpointError on any mismatch.
    """
    path = Path(path)
    config, state = _read(path)
    sha256 = _sha256(path)
    if expected_sha256 is not None and sha256 != expected_sha256:
        raise CheckpointError(f"--init weights {path} changed since the run was configured (sha256 {sha256[:12]} "
                              f"now, {expected_sha256[:12]} before)")
    want = model.config
    for key in ("method", "task", "model_version"):
        if config.get(key) != want.get(key):
            raise CheckpointError(f"--init weights {path} are {key} {config.get(key)!r}; this run trains "
                                  f"{key} {want.get(key)!r}")
    have_preset, want_preset = config.get("preset"), want.get("preset")
    if have_preset != want_preset:
        name = have_preset.get("name") if isinstance(have_preset, dict) else have_preset
        detail = _preset_difference(have_preset, want_preset) if isinstance(have_preset, dict) else ""
        raise CheckpointError(f"--init weights {path} are preset {name!r}; this run trains preset "
                              f"{want_preset.get('name')!r}" + (f" ({detail})" if detail else ""))
    expected = model.state_dict()
    missing, unexpected = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing or unexpected:
        raise CheckpointError(f"--init weights {path} do not fit the {want['method']} model: missing "
                              f"{missing[:3]}, unexpected {unexpected[:3]}")
    for key, value in state.items():
        if value.shape != expected[key].shape or value.dtype != expected[key].dtype:
            raise CheckpointError(f"--init weights {path}: tensor {key} has shape/dtype {tuple(value.shape)}/"
                                  f"{value.dtype}, the model's is {tuple(expected[key].shape)}/"
                                  f"{expected[key].dtype}")
    model.load_state_dict(state, strict=True)
    preset_name = want_preset.get("name") if isinstance(want_preset, dict) else want_preset
    return {"path": str(path), "sha256": sha256, "method": want["method"], "preset": preset_name,
            "task": want["task"]}


def check_init_weights(path, method: str, preset: str, task: str) -> dict:
    """:func:`init_weights` on a throw-away model of (method, preset, task): fails before a
    run starts, and gives the record (with the sha256 the trainer checks again)."""
    from o2o_core.models import build_model

    return init_weights(build_model(method, preset, task), path)
