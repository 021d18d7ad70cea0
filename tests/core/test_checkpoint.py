"""Checkpoints: bit-exact round trip, no unpickling, clear errors on wrong/corrupted/tampered files."""

import json

import pytest
import torch
from safetensors.torch import save_file

from o2o_core.models import build_model
from o2o_core.models.checkpoint import (
    CheckpointError,
    canonical_safetensors,
    load_checkpoint,
    read_checkpoint_meta,
    save_checkpoint,
)

#: Checkpoints of the few-point ``tiny_preset`` model (tests/conftest.py), one torch thread.
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _trained_model(preset, method="ours", task="pushing"):
    """(eval-mode model whose weights and BN statistics are off their defaults,
    (scene, normals, object, query) inputs of the preset's sizes)."""
    torch.manual_seed(0)
    model = build_model(method, preset, task)
    g = torch.Generator().manual_seed(1)
    n, m = preset.n_scene, preset.n_object
    scene, obj = torch.rand(4, n, 3, generator=g), torch.rand(4, m, 3, generator=g) * 0.2
    normals = torch.nn.functional.normalize(torch.randn(4, n, 3, generator=g), dim=-1)
    query = torch.randint(0, n, (4, 2), generator=g)
    model(scene, normals, obj, query).sum().backward()      # BN running stats move off their defaults
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.01 * torch.randn(p.shape, generator=g))
    return model.eval(), (scene, normals, obj, query)


@pytest.mark.parametrize("method", ["ours", "b-bbox"])
def test_round_trip_is_bit_exact(tmp_path, method, tiny_preset):
    model, inputs = _trained_model(tiny_preset, method)
    weights, meta_path = save_checkpoint(tmp_path / "run" / "ckpt", model, {"data_digest": "sha256:abc", "step": 7})
    assert weights.name == "ckpt.safetensors" and meta_path.name == "ckpt.json"
    for path in (weights, meta_path, tmp_path / "run" / "ckpt"):
        loaded, meta = load_checkpoint(path)
        a, b = model.state_dict(), loaded.state_dict()
        assert a.keys() == b.keys()
        assert all(torch.equal(a[k], b[k]) and a[k].dtype == b[k].dtype for k in a)
        assert not loaded.training
        with torch.no_grad():
            assert torch.equal(model(*inputs), loaded(*inputs))
    assert meta["method"] == method and meta["task"] == "pushing" and meta["preset"] == "tiny"
    assert meta["data_digest"] == "sha256:abc" and meta["extra"]["step"] == 7
    assert meta["config"] == model.config and len(meta["weights_sha256"]) == 64


def test_tampered_weights_fail_clearly(tmp_path, tiny_preset):
    model, _ = _trained_model(tiny_preset)
    weights, _ = save_checkpoint(tmp_path / "c", model)
    data = bytearray(weights.read_bytes())
    data[-3] ^= 0x40
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="sha256"):
        load_checkpoint(weights)


def test_weights_swapped_under_a_matching_sha_are_rejected(tmp_path, tiny_preset):
    """A file whose JSON was rewritten to match foreign weights: shapes/config mismatch is caught."""
    model, _ = _trained_model(tiny_preset)
    weights, meta_path = save_checkpoint(tmp_path / "c", model)
    state = {k: v.clone() for k, v in model.state_dict().items()}
    first = next(iter(state))
    state[first] = torch.zeros(3, 3)
    meta = json.loads(meta_path.read_text())
    save_file(state, str(weights), metadata={"format": "o2o-afford-checkpoint", "config": json.dumps(meta["config"], sort_keys=True)})
    import hashlib
    meta["weights_sha256"] = hashlib.sha256(weights.read_bytes()).hexdigest()
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="shape"):
        load_checkpoint(weights)
    # the JSON claims another method than the weights' header
    meta["config"]["method"] = "ablated"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="config"):
        load_checkpoint(weights)


def test_pickle_or_garbage_is_not_loaded(tmp_path, tiny_preset):
    model, _ = _trained_model(tiny_preset)
    weights, meta_path = save_checkpoint(tmp_path / "c", model)
    torch.save(model.state_dict(), weights)             # a pickle under the right name
    import hashlib
    meta = json.loads(meta_path.read_text())
    meta["weights_sha256"] = hashlib.sha256(weights.read_bytes()).hexdigest()
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="safetensors"):
        load_checkpoint(weights)


def test_missing_and_malformed_metadata(tmp_path, tiny_preset):
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "nothing.safetensors")
    model, _ = _trained_model(tiny_preset)
    weights, meta_path = save_checkpoint(tmp_path / "c", model)
    meta_path.write_text("{not json")
    with pytest.raises(CheckpointError, match="JSON"):
        read_checkpoint_meta(weights)
    meta_path.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(CheckpointError, match="not an"):
        load_checkpoint(weights)
    meta_path.unlink()
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(weights)
    assert issubclass(CheckpointError, ValueError)


def test_extra_must_be_json(tmp_path, tiny_preset):
    model, _ = _trained_model(tiny_preset)
    with pytest.raises(ValueError):
        save_checkpoint(tmp_path / "c", model, {"bad": object()})


def test_one_home_for_the_shipped_weights_path():
    """The Predictor, the node and `ship` all use o2o_core.models.checkpoint.shipped_weights_path."""
    from pathlib import Path

    import o2o_core
    from o2o_afford_ros.predictor_cache import shipped_weights
    from o2o_core.models.checkpoint import SHIPPED_WEIGHTS_DIR, shipped_weights_path

    assert SHIPPED_WEIGHTS_DIR == Path(o2o_core.__file__).resolve().parent / "weights"
    assert shipped_weights_path("placement") == SHIPPED_WEIGHTS_DIR / "placement.safetensors"
    assert shipped_weights("fitting") == shipped_weights_path("fitting")
    with pytest.raises(ValueError):
        shipped_weights_path("juggling")


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_the_weights_file_gets_the_umasks_mode_like_its_sidecar(tmp_path, tiny_preset, umask):
    """safetensors creates its file 0600 whatever the umask: shipped weights must be readable
    by other users when the umask says so (and stay private when it does not)."""
    import os

    old = os.umask(umask)
    try:
        weights, meta = save_checkpoint(tmp_path / f"ckpt-{umask:o}", _trained_model(tiny_preset)[0])
    finally:
        os.umask(old)
    assert weights.stat().st_mode & 0o777 == meta.stat().st_mode & 0o777 == 0o666 & ~umask


def test_the_same_weights_are_the_same_bytes_whatever_order_safetensors_wrote_the_metadata_in(tmp_path):
    """safetensors writes header metadata in a per-process hash-map order; the canonical form
    sorts it, keeps the header's length and leaves the tensors where they were."""
    from safetensors.torch import load_file, save

    state = {"b": torch.arange(6, dtype=torch.float32).reshape(2, 3), "a": torch.ones(5)}
    data = save(state, metadata={"format": "f", "config": "{\"x\": 1}"})
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8:8 + n])
    # the same header with its metadata in the other order, as another process may write it
    flipped_meta = dict(reversed(list(header["__metadata__"].items())))
    flipped = json.dumps({**header, "__metadata__": flipped_meta}, separators=(",", ":")).encode()
    other = data[:8] + flipped + b" " * (n - len(flipped)) + data[8 + n:]
    assert other != data
    assert canonical_safetensors(other) == canonical_safetensors(data)
    path = tmp_path / "w.safetensors"
    path.write_bytes(canonical_safetensors(other))
    loaded = load_file(str(path))
    assert all(torch.equal(loaded[k], v) for k, v in state.items())


def test_saving_the_same_model_twice_gives_the_same_sha256(tmp_path, tiny_preset):
    model, _ = _trained_model(tiny_preset)
    _, first = save_checkpoint(tmp_path / "one", model)
    _, second = save_checkpoint(tmp_path / "two", model)
    assert json.loads(first.read_text())["weights_sha256"] == json.loads(second.read_text())["weights_sha256"]
