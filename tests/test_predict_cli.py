"""``o2o predict`` reads PLY clouds + a checkpoint and writes a heatmap PLY and PNG."""

import numpy as np
import pytest

from o2o_core.cli import main
from o2o_core.inference.bench_scene import mug_cloud, table_scan
from o2o_core.inference.benchmark import TINY
from o2o_core.io import read_ply, write_ply


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    from o2o_core.checkpoint import save_checkpoint
    from o2o_core.inference.random_model import randomised_model

    root = tmp_path_factory.mktemp("predict")
    xyz, normals = table_scan(TINY.n_scene, items=2, seed=3, dense=40000)
    write_ply(root / "scene.ply", xyz, normals=normals)
    write_ply(root / "object.ply", mug_cloud(TINY.n_object))
    save_checkpoint(root / "ckpt", randomised_model("ours", TINY, "placement", seed=1), extra={})
    return root


def test_predict_writes_ply_and_png(inputs, capsys):
    out = inputs / "out" / "heat.png"
    code = main(["predict", "--task", "placement", "--scene", str(inputs / "scene.ply"),
                 "--object", str(inputs / "object.ply"), "--weights", str(inputs / "ckpt.safetensors"),
                 "--out", str(out), "--top-k", "3", "--yaw-samples", "2", "--device", "cpu"])
    text = capsys.readouterr().out
    assert code == 0
    assert out.is_file() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cloud = read_ply(out.with_suffix(".ply"))
    heat = cloud.fields["affordance"]
    assert cloud.xyz.shape == (TINY.n_scene, 3) and cloud.colors.shape == (TINY.n_scene, 3)
    assert ((heat >= 0) & (heat <= 1)).all() and heat.std() > 0
    ranks = [line for line in text.splitlines() if line.strip()[:1].isdigit() and "." in line]
    assert 1 <= len(ranks) <= 3
    scores = [float(line.split()[1]) for line in ranks]
    assert scores == sorted(scores, reverse=True)


def test_predict_errors_exit_2(inputs, capsys):
    base = ["predict", "--scene", str(inputs / "scene.ply"), "--object", str(inputs / "object.ply")]
    assert main(base + ["--task", "fitting", "--weights", str(inputs / "ckpt.safetensors")]) == 2
    assert "trained for task 'placement'" in capsys.readouterr().err
    assert main(base + ["--task", "placement", "--weights", str(inputs / "nope.safetensors")]) == 2
    capsys.readouterr()
    bad = inputs / "nan.ply"
    write_ply(bad, np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=np.float32))
    assert main(["predict", "--task", "placement", "--scene", str(bad), "--object", str(inputs / "object.ply"),
                 "--weights", str(inputs / "ckpt.safetensors")]) == 2
    assert "NaN" in capsys.readouterr().err
