"""The node's ``object_mesh`` parameter, through ROS 2 (loopback only): a mesh file as the
acting object, the same heatmap as publishing its sampled cloud, ``object_cloud`` taking
over, a bad mesh rejected with a reason (at run time and at start-up).

One node process (seeded random placement weights, o2o_core.benchmarks.random_model: this
checks the plumbing, not the predictions) in a random ROS_DOMAIN_ID and namespace.
"""

from __future__ import annotations

import os
import random
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")
pytest.importorskip("o2o_afford_msgs.msg")

from helpers.node_process import node_command, node_env, running_node

from o2o_afford_ros import pointcloud2 as pc2
from o2o_core.io.mesh import mesh_cloud

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = random.Random(os.getpid() + 7).randint(101, 200)
NAMESPACE = f"/t_mesh_{os.getpid()}"
SCALE, FRAME = 0.5, [0.3, -0.2, 0.1, 0.4, 0.0, 0.7]   # non-trivial: scale and pose must be applied


def _scene(n=1200):
    """A table top with a box standing on it: xyz [n, 3] f32, z up (metres)."""
    rng = np.random.default_rng(11)
    xyz = np.c_[rng.uniform(-0.4, 0.4, (n, 2)), np.full((n, 1), 0.7)]
    box = rng.random(n) < 0.25
    xyz[box, 2] = 0.7 + rng.uniform(0, 0.15, box.sum())
    xyz[box, 0] = 0.1
    return xyz.astype(np.float32)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    import trimesh

    from o2o_core.benchmarks.random_model import randomised_model
    from o2o_core.models.checkpoint import save_checkpoint

    root = tmp_path_factory.mktemp("mesh_node")
    # random weights whose logits spread (an untrained model's heatmap hardly depends on the object)
    weights, _ = save_checkpoint(root / "placement", randomised_model("ours", "small", "placement", seed=0), {})
    trimesh.creation.cylinder(radius=0.08, height=0.24, sections=24).export(root / "mug.obj")
    trimesh.creation.box(extents=(0.3, 0.1, 0.06)).export(root / "box.stl")
    (root / "broken.obj").write_text("this is not a mesh\n")
    return {"weights": str(weights), "mug": str(root / "mug.obj"), "box": str(root / "box.stl"),
            "broken": str(root / "broken.obj"), "root": root}


def _node_params(files, *params) -> tuple[str, ...]:
    return (f"weights:={files['weights']}", "device:=cpu", "warn_throttle_s:=0.0", *params)


@pytest.fixture(scope="module")
def client(files):
    log_path = files["root"] / "node.log"
    frame = "[" + ", ".join(str(v) for v in FRAME) + "]"
    params = _node_params(files, f"object_mesh:={files['mug']}", f"object_mesh_scale:={SCALE}",
                          f"object_mesh_frame:={frame}")
    with running_node(NAMESPACE, DOMAIN, log_path, *params, client_name="mesh_client") as run:
        run.client.log_path = log_path
        yield run.client


def _heat(client, scene) -> np.ndarray:
    got = client.request(scene, topics=("affordance_cloud",), timeout=90.0)
    assert got is not None, client.log_path.read_text()[-3000:]
    return pc2.read_points_numpy(got["affordance_cloud"][1])[:, 3].copy()


def _source(client, want: str) -> bool:
    return client.spin_until(lambda: client.diagnostics_values().get("object_source") == want, 10.0)


def test_mesh_equals_its_sampled_cloud_and_object_cloud_takes_over(client, files):
    scene = _scene()
    assert _source(client, "object_mesh"), client.diagnostics_values()
    from_mesh = _heat(client, scene)           # no object_cloud yet: the mesh is the acting object
    assert from_mesh.std() > 0

    # the same points (same sampler, seed, m = the small preset's 128) published as a cloud
    sampled = mesh_cloud(files["mug"], 128, scale=SCALE, frame=FRAME, seed=0)
    assert client.publish_object(sampled, "base_link", confirm_timeout=30.0)
    assert _source(client, "object_cloud")
    np.testing.assert_allclose(_heat(client, scene), from_mesh, rtol=0, atol=1e-6)

    # another object_cloud takes over from the mesh (and the heatmaps tell objects apart)
    other = mesh_cloud(files["box"], 128, seed=1)
    assert client.publish_object(other, "base_link", confirm_timeout=30.0)
    from_other = _heat(client, scene)
    assert np.abs(from_other - from_mesh).max() > 1e-4

    # setting a mesh makes it the acting object again, until the next object_cloud
    assert client.set_parameters({"object_mesh": files["box"], "object_mesh_scale": 1.0,
                                  "object_mesh_frame": [0.0] * 6}) == (True, "")
    assert _source(client, "object_mesh")
    from_box = _heat(client, scene)
    assert np.abs(from_box - from_other).max() > 1e-5         # seed 0 samples, not the seed-1 cloud
    expected = client.call_predict(client.cloud(scene), client.cloud(mesh_cloud(files["box"], 128)))
    assert expected.success, expected.message
    np.testing.assert_allclose(from_box, pc2.read_points_numpy(expected.result.affordance_cloud)[:, 3],
                               rtol=0, atol=1e-6)


@pytest.mark.parametrize("key, fragment", [
    ("missing", "no such mesh file"), ("broken", "no triangles"), ("bad_ending", "unsupported mesh file"),
])
def test_bad_mesh_is_rejected_with_a_reason(client, files, key, fragment):
    path = {"missing": str(files["root"] / "nope.obj"), "broken": files["broken"],
            "bad_ending": str(files["weights"])}[key]
    ok, reason = client.set_parameters({"object_mesh": path})
    assert not ok and "cannot load object_mesh" in reason and fragment in reason, reason
    assert client.get_parameters(["object_mesh"]) == {"object_mesh": files["box"]}   # unchanged
    ok, reason = client.set_parameters({"object_mesh_scale": 0.0})
    assert not ok and "object_mesh_scale" in reason


def test_bad_mesh_at_start_up_stops_the_node_with_one_clear_line(files):
    cmd = node_command(NAMESPACE, *_node_params(files, f"object_mesh:={files['broken']}"))
    run = subprocess.run(cmd, capture_output=True,
                         text=True, timeout=120, env=node_env(DOMAIN))
    assert run.returncode == 2, run.stderr[-2000:]
    assert "cannot load object_mesh" in run.stderr and "broken.obj" in run.stderr
    assert "Traceback" not in run.stderr
