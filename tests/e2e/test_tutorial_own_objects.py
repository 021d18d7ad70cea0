"""docs/tutorial_own_objects.md end to end on a tiny catalogue of two meshes built here:
catalogue -> ``o2o assets prepare`` -> ``o2o datagen --catalog`` -> ``o2o train --init`` the
shipped placement weights -> ``o2o eval`` -> the node with the new weights and ``object_mesh``.

The meshes: a box-shaped table (category table, a heavy scene object) and a small box
(category box, the acting object and clutter), both in metres (``keep_units``).  Their
sizes are nudged until both land in train_cat_train_shape (the split follows a mesh's
content, sim_datagen/assets/catalog.py), so the training split is drawn from the
catalogue alone (``--no-procedural``); the evaluation splits, where the catalogue has no
instance, are procedural.  Sizes are tiny (256 scan points, 10 training steps): this checks
the plumbing, not the quality.  The node test reuses the pipeline's run; ROS traffic stays
on loopback (tests/conftest.py, tools/hermetic.sh), in a random domain and namespace.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "o2o_core" / "weights" / "placement.safetensors"
SPLITS = ("train_cat_train_shape", "train_cat_test_shape", "test_cat")
TINY_DATA = ["--points", "256", "--object-points", "64", "--image-size", "96", "--trials-per-scene", "6",
             "--no-progress"]


def _o2o(*args) -> str:
    """``o2o ARGS`` in this process (no interpreter start-up per step) -> what it wrote on stderr."""
    import contextlib
    import io

    from o2o_core import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = cli.main(list(args))
    assert code == 0, f"o2o {' '.join(args)}:\n{err.getvalue()[-3000:]}"
    return err.getvalue()


def _meshes_in_training_split(folder: Path) -> dict:
    """A table-sized box and a small box whose content puts both in train_cat_train_shape."""
    import trimesh

    from sim_datagen.assets.catalog import CatalogEntry

    folder.mkdir(parents=True, exist_ok=True)
    found = {}
    for name, category, extents in (("table", "table", (0.9, 0.6, 0.72)), ("box", "box", (0.12, 0.08, 0.06))):
        path = folder / f"{name}.obj"
        for k in range(40):
            trimesh.creation.box(extents=(extents[0] + 0.002 * k, *extents[1:])).export(path)
            if CatalogEntry(category, "file", path.resolve()).split() == "train_cat_train_shape":
                break
        else:
            raise AssertionError(f"no {name} size in training split")
        found[name] = path
    return found


@pytest.fixture(scope="module")
def tutorial(tmp_path_factory):
    import torch

    root = tmp_path_factory.mktemp("own_objects")
    threads = torch.get_num_threads()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("O2O_ASSET_CACHE", str(root / "asset-cache"))      # also seen by the spawned workers
        meshes = _meshes_in_training_split(root / "my_meshes")
        catalog = root / "my_objects.yaml"
        catalog.write_text("assets:\n"
                           "  - {path: my_meshes/table.obj, category: table, keep_units: true}\n"
                           "  - {path: my_meshes/box.obj, category: box, keep_units: true}\n")
        _o2o("assets", "prepare", "--catalog", str(catalog), "--quiet")
        data, run = root / "data", root / "run"
        log = _o2o("datagen", "--task", "placement", "--split", SPLITS[0], "--trials", "24", "--out", str(data),
                   "--catalog", str(catalog), "--no-procedural", "--trials-per-shard", "24", *TINY_DATA)
        assert "catalogue table x1" in log and "catalogue box x1" in log
        for seed, split in enumerate(SPLITS[1:], start=1):      # procedural; little clutter, for speed
            _o2o("datagen", "--task", "placement", "--split", split, "--trials", "8", "--out", str(data),
                 "--seed", str(seed), "--catalog", str(catalog), "--trials-per-shard", "8",
                 "--env-config", '{"max_clutter": 3}', *TINY_DATA)
        _o2o("train", "--task", "placement", "--data", str(data), "--out", str(run), "--init", str(SHIPPED),
             "--steps", "10", "--batch-size", "8", "--threads", "2", "--scene-points", "256",
             "--object-points", "64", "--log-every", "5", "--val-every", "10", "--checkpoint-every", "10",
             "--no-progress", "--no-tensorboard")
        report = root / "report.json"
        _o2o("eval", "--task", "placement", "--data", str(data), "--runs", str(run), "--out", str(report),
             "--no-progress", "--threads", "2")
        torch.set_num_threads(threads)
        yield {"root": root, "catalog": catalog, "meshes": meshes, "data": data, "run": run,
               "report": json.loads(report.read_text())}


def test_catalogue_to_fine_tuned_weights_and_evaluation(tutorial):
    from sim_datagen.generation.catalog_spec import resolve_catalog

    manifest = json.loads((tutorial["data"] / "placement" / SPLITS[0] / "manifest.json").read_text())
    assert manifest["trials"] == 24 and 0 < manifest["positives"] < 24
    # the training split holds the user's objects only, and says which catalogue it came from
    assert set(manifest["scene_categories"]) == {"table"} and set(manifest["object_categories"]) == {"box"}
    catalog = manifest["config"]["catalog"]
    assert catalog["digest"] == resolve_catalog(tutorial["catalog"])["digest"] and catalog["skipped_count"] == 0
    # the evaluation splits: procedural assets fill what the catalogue lacks
    held_out = json.loads((tutorial["data"] / "placement" / SPLITS[2] / "manifest.json").read_text())
    assert held_out["config"]["catalog"]["procedural"] is True and "table" not in held_out["scene_categories"]
    # the run started from the shipped weights and says so
    meta = json.loads((tutorial["run"] / "checkpoint.json").read_text())
    assert meta["extra"]["train_config"]["init"] == str(SHIPPED) and meta["extra"]["step"] == 10
    for split in SPLITS[1:]:
        metrics = tutorial["report"]["runs"][0]["metrics"][split]
        assert metrics["count"] == 8 and 0.0 <= metrics["f_score"] <= 1.0


@pytest.mark.ros
def test_the_node_serves_the_new_weights_with_the_mesh_as_acting_object(tutorial):
    pytest.importorskip("rclpy")
    pytest.importorskip("o2o_afford_msgs.msg")
    from o2o_afford_ros import pointcloud2 as pc2
    from o2o_afford_ros.demo.client import AffordanceClient

    weights = tutorial["run"] / "checkpoint.safetensors"
    sha16 = json.loads((tutorial["run"] / "checkpoint.json").read_text())["weights_sha256"][:16]
    shard = sorted((tutorial["data"] / "placement" / SPLITS[0]).glob("shard-*.h5"))[0]
    with h5py.File(shard) as h5:                # one of the scans the run trained on (cambase, z up)
        scene, normals = h5["scans/xyz"][0].astype(np.float32), h5["scans/normals"][0].astype(np.float32)
    domain = random.Random(os.getpid() + 23).randint(101, 200)
    namespace = f"/t_own_{os.getpid()}"
    cmd = [sys.executable, str(ROOT / "scripts" / "affordance_node"), "--ros-args", "-r", f"__ns:={namespace}",
           "-p", "task:=placement", "-p", f"weights:={weights}", "-p", "device:=cpu",
           "-p", f"object_mesh:={tutorial['meshes']['box']}", "-p", "object_mesh_scale:=1.0"]
    log_path = tutorial["root"] / "node.log"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
    client = AffordanceClient(namespace, node_name="own_objects_client", domain_id=domain)
    try:
        assert client.wait_for_node(90.0), log_path.read_text()[-3000:]
        got = client.request(scene, normals=normals, topics=("result", "affordance_cloud"), timeout=90.0)
        assert got is not None, f"{client.diagnostics_values()}\n{log_path.read_text()[-3000:]}"
        assert got["result"][1].model_id == sha16          # the fine-tuned weights, not the shipped ones
        heat = pc2.read_points_numpy(got["affordance_cloud"][1])[:, 3]
        assert heat.shape == (len(scene),) and np.isfinite(heat).all() and 0 <= heat.min() <= heat.max() <= 1
        assert client.spin_until(lambda: client.diagnostics_values().get("object_source") == "object_mesh", 10.0)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
