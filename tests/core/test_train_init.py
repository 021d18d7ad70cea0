"""``o2o train --init WEIGHTS``: the run starts from those weights (fresh optimiser), records them,
and refuses weights of another task, method or preset, with mis-shaped tensors or without sidecar."""

import hashlib
import json
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

from o2o_core import cli
from o2o_core.models import build_model
from o2o_core.models.checkpoint import CheckpointError, save_checkpoint
from o2o_core.training.init_weights import init_weights
from o2o_core.training.synthetic import write_synthetic_split

pytestmark = pytest.mark.usefixtures("one_torch_thread")

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "o2o_core" / "weights" / "placement.safetensors"
TINY = ["--batch-size", "8", "--scene-points", "128", "--object-points", "32", "--threads", "1",
        "--val-size", "0", "--no-progress", "--no-tensorboard", "--log-every", "1"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("init-data")
    write_synthetic_split(root, "placement", "train_cat_train_shape", scans=4, trials_per_scan=8, n=256, m=48, seed=0)
    return root


def _train(data, out, *extra):
    return cli.main(["train", "--task", "placement", "--data", str(data), "--out", str(out), *TINY, *extra])


def _distance(a: dict, b: dict) -> float:
    """Mean absolute difference over every float tensor."""
    diffs = [(a[k].float() - b[k].float()).abs().mean().item() for k in a if a[k].is_floating_point()]
    return sum(diffs) / len(diffs)


def test_init_loads_the_weights_into_the_model():
    model = build_model("ours", "small", "placement")
    record = init_weights(model, SHIPPED)
    shipped = load_file(str(SHIPPED))
    assert all(torch.equal(v, shipped[k]) for k, v in model.state_dict().items())
    assert record["sha256"] == hashlib.sha256(SHIPPED.read_bytes()).hexdigest()
    assert (record["method"], record["preset"], record["task"]) == ("ours", "small", "placement")


def test_a_run_starts_from_the_weights_with_a_fresh_optimiser_and_records_them(data, tmp_path):
    assert _train(data, tmp_path / "init", "--steps", "2", "--lr-horizon", "3", "--init", str(SHIPPED)) == 0
    assert _train(data, tmp_path / "fresh", "--steps", "2") == 0
    shipped = load_file(str(SHIPPED))
    near = _distance(load_file(str(tmp_path / "init" / "checkpoint.safetensors")), shipped)
    far = _distance(load_file(str(tmp_path / "fresh" / "checkpoint.safetensors")), shipped)
    assert near < 0.1 * far, (near, far)           # two Adam steps away from the shipped weights
    state = torch.load(tmp_path / "init" / "train_state.pt", weights_only=True)
    assert {int(s["step"]) for s in state["optimizer"]["state"].values()} == {2}     # fresh optimiser
    config = json.loads((tmp_path / "init" / "checkpoint.json").read_text())["extra"]["train_config"]
    assert config["init"] == str(SHIPPED)
    assert config["init_sha256"] == hashlib.sha256(SHIPPED.read_bytes()).hexdigest()
    # a resumed run keeps the record; --init and --resume together are refused
    assert _train(data, tmp_path / "init", "--steps", "3", "--resume") == 0
    config = json.loads((tmp_path / "init" / "checkpoint.json").read_text())["extra"]["train_config"]
    assert config["init"] == str(SHIPPED) and config["steps"] == 3
    assert _train(data, tmp_path / "init", "--steps", "4", "--resume", "--init", str(SHIPPED)) == 2


@pytest.mark.parametrize("weights, args, fragment", [
    ("fitting", [], "are task 'fitting'; this run trains task 'placement'"),
    ("placement", ["--method", "b-posnor"], "are method 'ours'; this run trains method 'b-posnor'"),
    ("placement", ["--preset", "paper"], "are preset 'small'; this run trains preset 'paper'"),
])
def test_weights_of_another_task_method_or_preset_are_refused(data, tmp_path, capsys, weights, args, fragment):
    path = REPO / "o2o_core" / "weights" / f"{weights}.safetensors"
    assert _train(data, tmp_path / "run", "--steps", "1", "--init", str(path), *args) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err
    assert not (tmp_path / "run" / "checkpoint.safetensors").exists()


def test_a_mis_shaped_tensor_or_weights_without_their_sidecar_are_refused(data, tmp_path, capsys):
    model = build_model("ours", "small", "placement")
    weights, meta_path = save_checkpoint(tmp_path / "bad", model)
    state = {k: v.clone() for k, v in model.state_dict().items()}
    key = next(k for k, v in state.items() if v.dim() == 2)
    state[key] = torch.zeros(state[key].shape[0], state[key].shape[1] + 1)
    save_file(state, str(weights), metadata={"format": "o2o-afford-checkpoint",
                                             "config": json.dumps(model.config, sort_keys=True)})
    meta = json.loads(meta_path.read_text())
    meta["weights_sha256"] = hashlib.sha256(weights.read_bytes()).hexdigest()     # consistent, but mis-shaped
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=f"tensor {key} has shape"):
        init_weights(build_model("ours", "small", "placement"), weights)
    assert _train(data, tmp_path / "run", "--steps", "1", "--init", str(weights)) == 2
    assert f"tensor {key} has shape" in capsys.readouterr().err
    meta_path.unlink()
    with pytest.raises(CheckpointError, match="metadata .* not found"):
        init_weights(build_model("ours", "small", "placement"), weights)
    with pytest.raises(CheckpointError, match="not found"):
        init_weights(model, tmp_path / "missing.safetensors")
