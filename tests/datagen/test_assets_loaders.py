"""Real-data loaders on fixtures built here: PartNet-Mobility, ShapeNet, plain files, catalogue."""

import numpy as np
import pytest
from helpers.asset_fixtures import l_shape, write_l_shape, write_partnet_cabinet, write_shapenet_can

from sim_datagen.assets import AssetLibrary
from sim_datagen.assets.catalog import load_catalog
from sim_datagen.assets.loaders import coacd_cache, load_file, load_partnet, load_shapenet
from sim_datagen.assets.size_ranges import largest_dimension_range

sapien = pytest.importorskip("sapien")


def test_partnet_mobility_folder(tmp_path):
    folder = write_partnet_cabinet(tmp_path / "partnet" / "100")
    a = load_partnet(folder, 0, 0, tmp_path / "cache")
    assert (a.category, a.source, a.kind) == ("cabinet", "partnet", "articulated")
    roles = {p.link: p.role for p in a.parts}
    assert roles["link_1"] == "drawer" and roles["link_2"] == "door" and roles["link_0"] == "body"
    drawer = next(p for p in a.parts if p.link == "link_1")
    s = a.meta["urdf_scale"]
    assert drawer.joint_type == "prismatic" and drawer.limits == pytest.approx((0.0, 0.25 * s))
    lo, hi = largest_dimension_range("cabinet")
    assert lo <= a.size.max() <= hi + 1e-9
    collision_urdf = a.urdf_collision_only_path
    assert "<visual" not in collision_urdf.read_text() and a.urdf_path == (folder / "mobility.urdf").resolve()

    from sim_datagen.physics import entity_world_meshes, load_articulated, make_scene
    scene = make_scene()
    art = load_articulated(scene, a, sapien.Pose())
    assert sorted(j.name for j in art.active_joints) == ["joint_1", "joint_2"]
    pts = np.concatenate([m.vertices for m, _ in entity_world_meshes(art)])
    assert pts.min(0)[2] == pytest.approx(0.0, abs=1e-4)                  # bottom on the ground
    assert np.allclose((pts.min(0)[:2] + pts.max(0)[:2]) / 2, 0, atol=1e-4)
    # PartNet fronts face -x; ours face +x: the drawer pulls out towards +x in the world
    link = next(l for l in art.links if l.name == "link_1")
    x0 = link.entity_pose.p[0]
    names = [j.name for j in art.active_joints]
    q = np.zeros(art.dof, np.float32)
    q[names.index("joint_1")] = 0.1
    art.set_qpos(q)
    assert link.entity_pose.p[0] - x0 == pytest.approx(0.1, abs=1e-4)
    fk = a.link_transforms({"joint_1": 0.1})["link_1"]
    assert np.allclose(fk[:3, 3], link.entity_pose.p, atol=1e-4)


def test_shapenet_model_is_turned_z_up_and_scaled(tmp_path):
    folder = write_shapenet_can(tmp_path / "ShapeNetCore.v2")
    a = load_shapenet(folder, 3, 0, tmp_path / "cache")
    assert (a.category, a.source, a.kind) == ("can", "shapenet", "item")
    size = a.size
    assert size[2] == pytest.approx(size.max()) and size[0] == pytest.approx(size[1], rel=0.02)
    lo, hi = largest_dimension_range("can")
    assert lo <= size[2] <= hi
    assert a.visual_mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-9)
    assert load_shapenet(folder, 3, 0, tmp_path / "cache", size=0.1).size[2] == pytest.approx(0.1)
    with pytest.raises(ValueError, match="synset"):
        load_shapenet(_move_synset(folder, tmp_path), 0, 0, tmp_path / "cache")


def _move_synset(folder, tmp_path):
    import shutil
    target = tmp_path / "99999999" / folder.name
    shutil.copytree(folder, target)
    return target


def test_concave_file_gets_a_cached_convex_decomposition(tmp_path, monkeypatch):
    path = write_l_shape(tmp_path / "data" / "kettle" / "odd.obj")
    cache = tmp_path / "cache"
    a = load_file(path, "kettle", 0, 0, cache, keep_units=True)
    assert a.kind == "item" and len(a.collision_parts) >= 2
    assert all(p.is_convex for p in a.collision_parts)
    total = sum(p.volume for p in a.collision_parts)
    assert total == pytest.approx(l_shape().volume, rel=0.1)                   # the cavity corner stays empty
    assert np.allclose(a.size, l_shape().extents, atol=1e-6)
    assert len(list((cache / "coacd").glob("*.npz"))) == 1
    monkeypatch.setattr(coacd_cache, "decompose", lambda *a, **k: pytest.fail("decomposed again"))
    again = load_file(path, "kettle", 1, 0, cache, keep_units=True)
    assert len(again.collision_parts) == len(a.collision_parts)


def test_convex_files_skip_coacd_and_heavy_mesh_becomes_fixed_body(tmp_path, monkeypatch):
    import trimesh
    monkeypatch.setattr("coacd.run_coacd", lambda *a, **k: pytest.fail("coacd on a convex mesh"))
    box = tmp_path / "table.stl"
    trimesh.creation.box((1.0, 0.6, 0.05)).export(box)
    a = load_file(box, "table", 0, 0, tmp_path / "cache", size=1.2)
    assert a.kind == "articulated" and [p.role for p in a.parts] == ["body"]
    assert a.size.max() == pytest.approx(1.2)
    from sim_datagen.physics import load_articulated, make_scene
    scene = make_scene()
    art = load_articulated(scene, a, sapien.Pose())
    assert art.dof == 0 and len(art.links) == 2
    with pytest.raises(ValueError, match="unsupported"):
        (tmp_path / "x.txt").write_text("hi")
        load_file(tmp_path / "x.txt", "mug", 0, 0, tmp_path / "cache")
    with pytest.raises(FileNotFoundError):
        load_file(tmp_path / "missing.obj", "mug", 0, 0, tmp_path / "cache")


def test_folder_and_yaml_catalogue_feed_the_library(tmp_path):
    root = tmp_path / "data"
    write_partnet_cabinet(root / "partnet" / "100")
    write_shapenet_can(root / "shapenet")
    write_l_shape(root / "files" / "kettle" / "odd.obj")
    cat = load_catalog(root)
    assert {c: len(v) for c, v in cat.entries.items()} == {"cabinet": 1, "can": 1, "kettle": 1}
    lib = AssetLibrary(cache_dir=tmp_path / "cache", catalog=root)
    assert lib.get("cabinet", 0).source == "partnet" and lib.get("can", 0).source == "shapenet"
    assert lib.get("kettle", 0).source == "file" and lib.get("mug", 0).source == "procedural"
    with pytest.raises(ValueError, match="out of range"):
        lib.get("cabinet", 1)
    assert lib.indices("cabinet", "train_cat_train_shape") + lib.indices("cabinet", "train_cat_test_shape") == [0]
    yaml_path = tmp_path / "catalog.yaml"
    yaml_path.write_text("assets:\n  - {path: data/files/kettle/odd.obj, category: jar, up: y, size: 0.15}\n"
                         "folders: [data/partnet]\n")
    lib = AssetLibrary(cache_dir=tmp_path / "cache", catalog=yaml_path, procedural=False)
    jar = lib.get("jar", 0)
    assert jar.source == "file" and jar.size.max() == pytest.approx(0.15)
    assert lib.get("cabinet", 0).source == "partnet"
    with pytest.raises(ValueError, match="procedural=False"):
        lib.get("mug", 0)
    write_l_shape(root / "misc" / "odd.obj")
    bad = tmp_path / "bad.yaml"
    bad.write_text("assets:\n  - {path: data/misc/odd.obj}\n")
    with pytest.raises(ValueError, match="category"):
        load_catalog(bad)


def test_prepare_command_caches_everything_once(tmp_path):
    from o2o_core.cli import main
    root = tmp_path / "data"
    write_partnet_cabinet(root / "partnet" / "100")
    write_l_shape(root / "files" / "kettle" / "odd.obj")
    cache = tmp_path / "cache"
    assert main(["assets", "prepare", "--catalog", str(root), "--cache-dir", str(cache), "--quiet"]) == 0
    assert list((cache / "coacd").glob("*.npz")) and list((cache / "real").rglob("*_collision.urdf"))
    assert main(["assets", "prepare", "--catalog", str(tmp_path / "nothing"), "--quiet"]) == 2
