"""``o2o datagen --catalog`` / ``o2o audit --catalog``: identity compatibility without a catalogue,
digest and content-keyed splits, unusable entries reported once and skipped, resume refused
with another catalogue, workers (local processes, Ray) loading the catalogue themselves.

Generation runs on a test double (tests/helpers/catalog_fake_env.py: no physics) whose scenes and
acting objects come from the library the worker built from the catalogue.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import trimesh

from o2o_core.categories import shape_split
from sim_datagen.assets import AssetLibrary
from sim_datagen.assets.catalog import load_catalog
from sim_datagen.generation import GenerationConfig, generate
from sim_datagen.generation.catalog_spec import library_from_spec, resolve_catalog
from sim_datagen.generation.plan import identity_differences, load_or_create_plan

TESTS = Path(__file__).resolve().parents[1]
FAKE = "helpers.catalog_fake_env:make_catalog_fake_env"
SMALL = ["--points", "256", "--object-points", "32", "--image-size", "96", "--trials-per-scene", "5",
         "--no-progress"]

#: The plan identity of a run without --catalog, as every earlier version of the generator wrote it.
OLD_IDENTITY = {
    "task": "placement", "split": "train_cat_train_shape", "seed": 0, "trials_per_shard": 100,
    "trials_per_scene": 50, "n_points": 10000, "object_points": 1000, "camera": {"backend": "open3d"},
    "env_config": {}, "env_factory": "sim_datagen.generation.shard_worker:make_default_env",
    "max_scene_attempts": 200, "generator_version": "sim_datagen-gen/1",
}


@pytest.fixture(autouse=True)
def _fake_env_importable(monkeypatch, tmp_path):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.syspath_prepend(str(TESTS))
    monkeypatch.setenv("O2O_ASSET_CACHE", str(tmp_path / "asset-cache"))


def _catalogue(root: Path) -> Path:
    """safe (heavy) + jar (item): test categories, so always test_cat; plus three bad entries."""
    meshes = root / "meshes"
    meshes.mkdir(parents=True)
    trimesh.creation.box(extents=(0.5, 0.5, 0.6)).export(meshes / "safe.obj")
    trimesh.creation.cylinder(radius=0.05, height=0.15, sections=16).export(meshes / "jar.obj")
    (meshes / "broken.obj").write_text("not a mesh\n")
    (meshes / "bad.urdf").write_text("<robot name='x'><link name='a'>\n")
    yaml = root / "real.yaml"
    yaml.write_text("assets:\n  - {path: meshes/safe.obj, category: safe}\n  - {path: meshes/jar.obj, category: jar}\n"
                    "  - {path: meshes/broken.obj, category: bucket}\n  - {path: meshes/gone.obj, category: jar}\n"
                    "  - {path: meshes/bad.urdf, category: microwave}\n")
    return yaml


def _datagen(out, catalog, *extra, split="test_cat"):
    cmd = [sys.executable, "-m", "o2o_core.cli", "datagen", "--task", "placement", "--split", split,
           "--out", str(out), "--env-factory", FAKE, "--catalog", str(catalog), *SMALL, *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def _shard_assets(split_dir) -> tuple[set, set]:
    scenes, acting = set(), set()
    for path in sorted(Path(split_dir).glob("shard-*.h5")):
        with h5py.File(path) as h5:
            scenes |= {(m["scene_category"], m["scene_source"]) for m in map(json.loads, h5["scans/meta"][()])}
            acting |= {(m["object_category"], m["object_index"]) for m in map(json.loads, h5["trials/meta"][()])}
    return scenes, acting


def test_identity_without_catalogue_is_the_old_one_and_old_plans_resume(tmp_path):
    cfg = GenerationConfig(task="placement", split="train_cat_train_shape", trials=10, out=str(tmp_path))
    assert json.loads(json.dumps(cfg.identity())) == OLD_IDENTITY
    # a split directory the earlier generator created resumes, and keeps its identity
    split_dir = cfg.split_dir
    split_dir.mkdir(parents=True)
    (split_dir / "plan.json").write_text(json.dumps({"identity": OLD_IDENTITY, "name_workers": 2}, indent=2,
                                                    sort_keys=True) + "\n")
    assert load_or_create_plan(cfg) == {"identity": OLD_IDENTITY, "name_workers": 2}
    # ... but not with a catalogue
    spec = resolve_catalog(_catalogue(tmp_path / "cat"))
    cfg.catalog = spec
    with pytest.raises(ValueError, match="generated without --catalog"):
        load_or_create_plan(cfg)
    assert identity_differences(OLD_IDENTITY, OLD_IDENTITY) == ""


def test_digest_follows_content_not_place_and_splits_are_keyed_by_content(tmp_path):
    yaml = _catalogue(tmp_path / "a")
    spec = resolve_catalog(yaml)
    assert spec["entries"] == {"jar": 1, "safe": 1} and spec["skipped_count"] == 3
    assert {s["path"] for s in spec["skipped"]} == {"meshes/broken.obj", "meshes/gone.obj", "meshes/bad.urdf"}
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    moved = resolve_catalog(tmp_path / "b" / "real.yaml")
    assert moved["digest"] == spec["digest"] and moved["path"] != spec["path"]
    cfg = dict(task="placement", split="test_cat", trials=5, out=str(tmp_path / "d"))
    old, new = (GenerationConfig(**cfg, catalog=s).identity() for s in (spec, moved))
    assert identity_differences(old, new) == ""                    # a moved catalogue resumes
    reworded = json.loads(json.dumps(new))
    reworded["catalog"]["skipped"][0]["reason"] = "said in other words"
    assert identity_differences(old, reworded) == ""
    reworded["catalog"]["skipped"] = reworded["catalog"]["skipped"][:1]         # but which entries counts
    assert "another catalogue" in identity_differences(old, reworded)
    trimesh.creation.cylinder(radius=0.06, height=0.15, sections=16).export(tmp_path / "b" / "meshes" / "jar.obj")
    changed = resolve_catalog(tmp_path / "b" / "real.yaml")
    assert changed["digest"] != spec["digest"]
    assert "another catalogue" in identity_differences(old, GenerationConfig(**cfg, catalog=changed).identity())

    # splits: a box's split is its content's, whatever its index (files sorting before it shift it)
    root = tmp_path / "splits" / "box"
    root.mkdir(parents=True)
    trimesh.creation.box(extents=(0.3, 0.2, 0.1)).export(root / "z_box.obj")
    first = load_catalog(tmp_path / "splits")
    entry = first.entries["box"][0]
    split = entry.split()
    assert split == shape_split("box", entry.shape_key())
    # add k boxes that sort before it, k chosen so that an index-keyed split would differ
    k = next(k for k in range(1, 30) if shape_split("box", k) != shape_split("box", 0))
    for i in range(k):
        trimesh.creation.box(extents=(0.3, 0.2, 0.1 + 0.01 * (i + 1))).export(root / f"a{i:02d}.obj")
    lib = AssetLibrary(cache_dir=tmp_path / "cache", catalog=tmp_path / "splits", procedural=False)
    index = [e.path.name for e in lib.catalog.entries["box"]].index("z_box.obj")
    assert index == k and lib.catalog.split_of("box", index) == split and lib.get("box", index).split == split
    for s in ("train_cat_train_shape", "train_cat_test_shape"):
        assert all(lib.get("box", i).split == s for i in lib.indices("box", s))


def test_datagen_skips_bad_entries_once_records_the_digest_and_refuses_another_catalogue(tmp_path):
    yaml = _catalogue(tmp_path / "cat")
    out = tmp_path / "data"
    r = _datagen(out, yaml, "--trials", "20", "--trials-per-shard", "10", "--workers", "2", "--no-procedural")
    assert r.returncode == 0, r.stderr[-3000:]
    for bad in ("meshes/broken.obj", "meshes/gone.obj", "meshes/bad.urdf"):
        assert r.stderr.count(f"skipped catalogue entry {bad}") == 1, r.stderr
    assert "catalogue safe x1" in r.stderr and "catalogue jar x1" in r.stderr
    split_dir = out / "placement" / "test_cat"
    manifest = json.loads((split_dir / "manifest.json").read_text())
    catalog = manifest["config"]["catalog"]
    assert catalog["digest"] == resolve_catalog(yaml)["digest"] and catalog["skipped_count"] == 3
    assert catalog["procedural"] is False and manifest["trials"] == 20
    # both worker processes built their library from the catalogue: only its assets appear
    assert _shard_assets(split_dir) == ({("safe", "file")}, {("jar", 0)})

    # resume with a changed catalogue: refused, naming the catalogue
    trimesh.creation.cylinder(radius=0.07, height=0.15, sections=16).export(tmp_path / "cat" / "meshes" / "jar.obj")
    r = _datagen(out, yaml, "--trials", "20", "--trials-per-shard", "10", "--no-procedural")
    assert r.returncode == 2 and "another catalogue" in r.stderr and "digest" in r.stderr, r.stderr[-2000:]
    assert len(r.stderr.strip().splitlines()[-1]) < 600 and "Traceback" not in r.stderr
    # ... and with procedural fill switched back on (another identity too)
    r = _datagen(out, yaml, "--trials", "20", "--trials-per-shard", "10")
    assert r.returncode == 2 and "another catalogue" in r.stderr


def test_without_procedural_a_split_the_catalogue_lacks_is_a_clear_error(tmp_path):
    yaml = _catalogue(tmp_path / "cat")
    r = _datagen(tmp_path / "data", yaml, "--trials", "5", "--no-procedural", split="train_cat_train_shape")
    assert r.returncode == 2 and "needs heavy and item categories" in r.stderr, r.stderr[-2000:]
    r = subprocess.run([sys.executable, "-m", "o2o_core.cli", "datagen", "--task", "placement", "--split",
                        "test_cat", "--trials", "5", "--out", str(tmp_path / "d"), "--no-procedural"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--no-procedural needs --catalog" in r.stderr


def test_worker_refuses_a_catalogue_changed_after_the_check(tmp_path):
    yaml = _catalogue(tmp_path / "cat")
    spec = resolve_catalog(yaml)
    (tmp_path / "cat" / "meshes" / "safe.obj").write_text((tmp_path / "cat" / "meshes" / "jar.obj").read_text())
    with pytest.raises(ValueError, match="changed since this run started"):
        library_from_spec(spec)


def test_audit_draws_from_the_catalogue(tmp_path):
    yaml = _catalogue(tmp_path / "cat")
    r = subprocess.run([sys.executable, "-m", "o2o_core.cli", "audit", "--task", "placement", "--split", "test_cat",
                        "--trials", "6", "--trials-per-scene", "3", "--points", "256", "--image-size", "96",
                        "--env-factory", FAKE, "--catalog", str(yaml), "--no-procedural", "--no-progress"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stderr.count("skipped catalogue entry meshes/broken.obj") == 1
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["catalog"]["digest"] == resolve_catalog(yaml)["digest"]
    assert set(result["acting_categories"]) == {"jar"} and set(result["scene_categories"]) == {"safe"}


@pytest.mark.ray
def test_ray_workers_load_the_catalogue_and_write_what_local_workers_write(tmp_path):
    if os.environ.get("O2O_IN_NETNS") != "1":
        pytest.skip("Ray may only start inside a private network namespace (docs/architecture.md); "
                    "run through tools/hermetic.sh, which sets O2O_IN_NETNS=1")
    spec = resolve_catalog(_catalogue(tmp_path / "cat"), procedural=False)
    common = dict(task="placement", split="test_cat", trials=20, workers=2, trials_per_shard=10, trials_per_scene=5,
                  n_points=256, object_points=32, camera={"backend": "open3d", "width": 96, "height": 96},
                  env_factory=FAKE, catalog=spec)
    local = generate(GenerationConfig(out=str(tmp_path / "local"), **common), show_progress=False)
    ray_m = generate(GenerationConfig(out=str(tmp_path / "ray"), **common), backend="ray", show_progress=False)
    assert ray_m["trials"] == local["trials"] == 20 and ray_m["config"]["catalog"]["digest"] == spec["digest"]
    for name in ("local", "ray"):
        assert _shard_assets(tmp_path / name / "placement" / "test_cat") == ({("safe", "file")}, {("jar", 0)})
    for shard in sorted((tmp_path / "local" / "placement" / "test_cat").glob("shard-*.h5")):
        with h5py.File(shard) as a, h5py.File(tmp_path / "ray" / "placement" / "test_cat" / shard.name) as b:
            assert (a["trials/label"][()] == b["trials/label"][()]).all()
            assert list(a["trials/meta"][()]) == list(b["trials/meta"][()])
