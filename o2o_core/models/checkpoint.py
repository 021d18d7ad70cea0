"""Checkpoints: safetensors weights + a JSON sidecar; loading never unpickles.

    save_checkpoint("run/checkpoint", model, extra={"data_digest": ..., "step": ...})
        -> run/checkpoint.safetensors, run/checkpoint.json
    model, meta = load_checkpoint("run/checkpoint.safetensors")   # or the .json, or the stem

The JSON holds ``format`` (= :data:`FORMAT`), ``format_version``, the model ``config``
(method, preset sizes, task, model_version), ``weights_file``, ``weights_sha256`` (of the
.safetensors file's bytes), ``num_parameters``, ``torch_version``, ``created_utc``,
``data_digest`` (from ``extra``, or None), ``weights`` (from ``extra`` where it says which
weights the file holds: ``ema``, the moving average of a training run's weights, or
``last``, its last weights; absent in checkpoints written before, which hold the last) and
``extra`` (JSON-able, caller's).  The model
config is also written into the safetensors header metadata, so a weights file that was
paired with the wrong JSON is detected.  That metadata is written in sorted order
(:func:`canonical_safetensors`), so the same tensors give the same bytes and sha256 in
every run.

Every problem while loading — a missing file, bad JSON, a sha256 mismatch (tampering or
corruption), an unreadable safetensors file, missing/unexpected/mis-shaped tensors —
raises :class:`CheckpointError` (a ValueError) with one clear line.
"""

from __future__ import annotations

import datetime
import hashlib
import json
from pathlib import Path

import torch

FORMAT = "o2o-afford-checkpoint"
FORMAT_VERSION = 1
WEIGHTS_SUFFIX = ".safetensors"
META_SUFFIX = ".json"
#: Where the shipped weights live: o2o_core/weights/<task>.safetensors (+ .json sidecar).
SHIPPED_WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"


def shipped_weights_path(task: str) -> Path:
    """Path of the shipped weights of ``task`` (``SHIPPED_WEIGHTS_DIR/<task>.safetensors``;
    it may not exist).  ValueError for an unknown task name."""
    from o2o_core.tasks import get_task

    return SHIPPED_WEIGHTS_DIR / f"{get_task(task).name}{WEIGHTS_SUFFIX}"


class CheckpointError(ValueError):
    """A checkpoint cannot be read or does not match what it claims to be."""


def _stem(path) -> Path:
    path = Path(path)
    return path.with_suffix("") if path.suffix in (WEIGHTS_SUFFIX, META_SUFFIX) else path


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def canonical_safetensors(data: bytes) -> bytes:
    """``data`` (a safetensors file's bytes) with its header metadata keys in sorted order.

    safetensors writes the ``__metadata__`` entries in the order of a Rust hash map, which
    changes from process to process; sorting them makes the same tensors and metadata the
    same bytes, hence the same ``weights_sha256``, in every run.  Only the order changes, so
    the header keeps its length and the tensors their offsets; bytes whose header would not
    fit its old length are returned as they are.
    """
    n = int.from_bytes(data[:8], "little")
    text = data[8:8 + n].decode("utf-8")
    header = json.loads(text)
    metadata = header.get("__metadata__")
    if not isinstance(metadata, dict):
        return data
    header["__metadata__"] = dict(sorted(metadata.items()))
    canonical = json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    if len(canonical) > n or json.loads(canonical) != json.loads(text):
        return data
    return data[:8] + canonical + b" " * (n - len(canonical)) + data[8 + n:]


def save_checkpoint(path_stem, model: torch.nn.Module, extra: dict | None = None) -> tuple[Path, Path]:
    """Write ``<stem>.safetensors`` and ``<stem>.json``; returns both paths.

    ``model`` must have a ``config`` dict (an :class:`~o2o_core.models.AffordanceModel`).
    ``extra`` must be JSON-able; its ``data_digest`` key is copied to the top level.
    """
    from safetensors.torch import save

    if not hasattr(model, "config"):
        raise ValueError("save_checkpoint needs a model with a .config dict (build it with build_model)")
    extra = dict(extra or {})
    try:
        extra_json = json.loads(json.dumps(extra))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"checkpoint extra must be JSON-able: {exc}") from None
    stem = _stem(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    weights, meta_path = stem.with_suffix(WEIGHTS_SUFFIX), stem.with_suffix(META_SUFFIX)
    config = model.config
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    weights.write_bytes(canonical_safetensors(
        save(state, metadata={"format": FORMAT, "config": json.dumps(config, sort_keys=True)})))
    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "config": config,
        "method": config.get("method"), "task": config.get("task"),
        "preset": config.get("preset", {}).get("name") if isinstance(config.get("preset"), dict) else config.get("preset"),
        "weights_file": weights.name, "weights_sha256": _sha256(weights),
        "num_parameters": int(sum(p.numel() for p in model.parameters())),
        "torch_version": torch.__version__,
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "data_digest": extra_json.get("data_digest"), "extra": extra_json,
    }
    if "weights" in extra_json:
        meta["weights"] = extra_json["weights"]
    meta_path.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    # safetensors creates its file 0600 whatever the umask; give the weights the sidecar's
    # mode (the umask's), so that shipped or shared weights are readable like the JSON
    weights.chmod(meta_path.stat().st_mode & 0o777)
    return weights, meta_path


def read_checkpoint_meta(path) -> dict:
    """The verified JSON sidecar of a checkpoint (sha256 of the weights checked)."""
    stem = _stem(path)
    meta_path, weights = stem.with_suffix(META_SUFFIX), stem.with_suffix(WEIGHTS_SUFFIX)
    if not meta_path.is_file():
        raise CheckpointError(f"checkpoint metadata {meta_path} not found")
    if not weights.is_file():
        raise CheckpointError(f"checkpoint weights {weights} not found")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"checkpoint metadata {meta_path} is not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{meta_path} is not an {FORMAT} file")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{meta_path} has format_version {meta.get('format_version')!r}, "
                              f"this code reads {FORMAT_VERSION}")
    if not isinstance(meta.get("config"), dict) or not isinstance(meta.get("weights_sha256"), str):
        raise CheckpointError(f"{meta_path} lacks its config or weights_sha256")
    if _sha256(weights) != meta["weights_sha256"]:
        raise CheckpointError(f"checkpoint weights {weights} do not match the sha256 in {meta_path.name} "
                              "(corrupted or tampered)")
    return meta


def load_checkpoint(path, device: str | torch.device = "cpu"):
    """Rebuild the model of a checkpoint: returns (model in eval mode on ``device``, meta dict)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file, safe_open

    from . import MODEL_VERSION, build_model

    meta = read_checkpoint_meta(path)
    weights = _stem(path).with_suffix(WEIGHTS_SUFFIX)
    config = meta["config"]
    try:
        with safe_open(str(weights), framework="pt") as fh:
            header = fh.metadata() or {}
        state = load_file(str(weights), device="cpu")
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"checkpoint weights {weights} are not a readable safetensors file: {exc}") from None
    if header.get("config") is None or json.loads(header["config"]) != config:
        raise CheckpointError(f"the config in {weights.name} differs from {_stem(path).name}{META_SUFFIX}")
    if config.get("model_version") != MODEL_VERSION:
        raise CheckpointError(f"checkpoint model_version {config.get('model_version')!r}; this code builds "
                              f"version {MODEL_VERSION}")
    try:
        model = build_model(config["method"], config["preset"], config["task"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint config cannot build a model: {exc}") from None
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise CheckpointError(f"checkpoint tensors do not fit a {config['method']} model: "
                              f"missing {missing[:3]}, unexpected {unexpected[:3]}")
    bad = [k for k, v in state.items() if v.shape != expected[k].shape or v.dtype != expected[k].dtype]
    if bad:
        raise CheckpointError(f"checkpoint tensor {bad[0]} has shape/dtype {tuple(state[bad[0]].shape)}/"
                              f"{state[bad[0]].dtype}, expected {tuple(expected[bad[0]].shape)}/{expected[bad[0]].dtype}")
    model.load_state_dict(state, strict=True)
    return model.to(device).eval(), meta
