"""``o2o predict`` reads PLY clouds + a checkpoint and writes a heatmap PLY and PNG."""

import numpy as np
import pytest

from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.scene import mug_cloud, table_scan
from o2o_core.cli import main
from o2o_core.io import read_ply, write_ply


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    from o2o_core.benchmarks.random_model import randomised_model
    from o2o_core.models.checkpoint import save_checkpoint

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


def _predict_heat(inputs, obj, out_name, *extra):
    out = inputs / out_name / "heat.png"
    code = main(["predict", "--task", "placement", "--scene", str(inputs / "scene.ply"), "--object", str(obj),
                 "--weights", str(inputs / "ckpt.safetensors"), "--out", str(out), "--device", "cpu", *extra])
    assert code == 0
    return read_ply(out.with_suffix(".ply")).fields["affordance"]


def test_predict_with_a_mesh_equals_its_sampled_cloud(inputs, capsys):
    import trimesh

    from o2o_core.io.mesh import mesh_cloud

    mesh = inputs / "mug.obj"
    trimesh.creation.cylinder(radius=0.08, height=0.2, sections=20).export(mesh)
    frame = ["0", "0", "0", "0.3", "0", "1.0"]
    from_mesh = _predict_heat(inputs, mesh, "mesh", "--object-scale", "0.5", "--object-frame", *frame)
    assert f"{TINY.n_object} object points sampled on the mesh" in capsys.readouterr().out
    write_ply(inputs / "mug_cloud.ply", mesh_cloud(mesh, TINY.n_object, 0.5, [float(v) for v in frame]))
    np.testing.assert_allclose(_predict_heat(inputs, inputs / "mug_cloud.ply", "cloud"), from_mesh, atol=1e-6)
    # a PLY with faces is a mesh too (its surface is sampled, not its vertices)
    trimesh.creation.cylinder(radius=0.08, height=0.2, sections=20).export(inputs / "mug_mesh.ply")
    _predict_heat(inputs, inputs / "mug_mesh.ply", "plymesh", "--object-points", "64")
    assert "64 object points sampled on the mesh" in capsys.readouterr().out


def test_predict_rejects_a_bad_mesh(inputs, capsys):
    base = ["predict", "--task", "placement", "--scene", str(inputs / "scene.ply"),
            "--weights", str(inputs / "ckpt.safetensors"), "--device", "cpu", "--out", str(inputs / "bad.png")]
    (inputs / "broken.obj").write_text("not a mesh\n")
    assert main(base + ["--object", str(inputs / "broken.obj")]) == 2
    assert "no triangles" in capsys.readouterr().err
    assert main(base + ["--object", str(inputs / "missing.stl")]) == 2
    assert "no such mesh file" in capsys.readouterr().err
    assert main(base + ["--object", str(inputs / "object.ply"), "--object-scale", "2"]) == 2
    assert "meshes only" in capsys.readouterr().err


def _ranked(text):
    return [line for line in text.splitlines() if line.strip()[:1].isdigit() and "." in line]


def test_predict_takes_the_nodes_suggestion_filters(inputs, capsys):
    """--min-score, --smoothing and the start-collision check reach the suggestion code, as
    the node's min_score, suggestion_smoothing and start_collision_check do."""
    base = ["predict", "--task", "placement", "--scene", str(inputs / "scene.ply"),
            "--object", str(inputs / "object.ply"), "--weights", str(inputs / "ckpt.safetensors"),
            "--out", str(inputs / "filters" / "heat.png"), "--top-k", "8", "--device", "cpu",
            "--min-distance", "0.01"]
    assert main(base) == 0
    text = capsys.readouterr().out
    assert "start-collision check:" in text
    ranked = _ranked(text)
    scores = [float(line.split()[1]) for line in ranked]
    assert len(scores) >= 3 and scores[0] > scores[-1]
    cut = scores[len(scores) // 2]
    assert main(base + ["--min-score", str(cut)]) == 0
    kept = [float(line.split()[1]) for line in _ranked(capsys.readouterr().out)]
    assert kept and min(kept) >= cut and len(kept) < len(scores)
    assert main(base + ["--smoothing", "0.08"]) == 0
    smoothed = _ranked(capsys.readouterr().out)
    assert [line.split()[2:5] for line in smoothed] != [line.split()[2:5] for line in ranked]  # other points
    assert main(base + ["--no-start-check"]) == 0
    assert "start-collision check:" not in capsys.readouterr().out
    assert main(base + ["--min-score", "1.5"]) == 2
    assert "--min-score" in capsys.readouterr().err
