"""The procedural asset library: the Asset fields, frames, determinism, variety, splits."""

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from o2o_core.categories import (
    ALL_CATEGORIES,
    HEAVY_CATEGORIES,
    ITEM_CATEGORIES,
    SPLITS,
    TEST_CATEGORIES,
    categories_for_split,
    shape_split,
)
from sim_datagen.assets import AssetLibrary, PartInfo
from sim_datagen.assets.export import export_asset

LIB = AssetLibrary()


@pytest.mark.parametrize("category", ITEM_CATEGORIES)
def test_item_fields_and_frame(category):
    for index in range(3):
        a = LIB.get(category, index)
        assert (a.category, a.index, a.seed, a.source, a.kind) == (category, index, 0, "procedural", "item")
        assert a.split == shape_split(category, index)
        v = a.visual_mesh
        assert v.is_watertight and v.is_volume and v.volume > 0
        lo, hi = v.bounds
        assert abs(lo[2]) < 1e-9 and np.allclose((lo[:2] + hi[:2]) / 2, 0, atol=1e-9)   # bottom z=0, centred
        assert np.allclose(a.size, hi - lo) and np.all(a.size > 0.02) and np.all(a.size < 0.6)
        assert a.collision_parts and all(p.is_convex and p.volume > 0 for p in a.collision_parts)
        cl = np.concatenate([p.vertices for p in a.collision_parts])
        assert cl.min(0)[2] > -1e-6 and np.all(cl.max(0) <= hi + 1e-6)   # collision inside the visual box
        assert a.density > 0 and 0.005 < a.mass < 40


def test_open_containers_keep_their_cavity_open():
    """A point inside a mug's cavity is outside every collision piece (no hull over the cavity)."""
    mug = LIB.get("mug", 0)
    cavity_point = np.array([[0.0, 0.0, mug.size[2] * 0.7]])
    assert not any(p.contains(cavity_point)[0] for p in mug.collision_parts)
    assert not mug.visual_mesh.contains(cavity_point)[0]


@pytest.mark.parametrize("category", HEAVY_CATEGORIES)
def test_articulated_fields(category):
    for index in range(3):
        a = LIB.get(category, index)
        assert a.kind == "articulated" and a.source == "procedural"
        parts = a.parts
        assert parts[0].role == "body" and parts[0].joint is None
        assert all(isinstance(p, PartInfo) and p.role in ("body", "drawer", "door", "shelf") for p in parts)
        for p in parts:
            if p.role == "drawer":
                assert p.joint_type == "prismatic" and 0 < p.limits[1] < 1.0
            if p.role == "door":
                assert p.joint_type == "revolute" and 1.0 < p.limits[1] < 2.1
            if p.role in ("drawer", "shelf"):
                assert p.up_surfaces and all(s.clearance > 0.02 for s in p.up_surfaces)
        meshes = a.link_meshes()
        assert set(meshes) == {p.link for p in parts} and all(meshes.values())
        lo, hi = a.spec.bounds()
        assert abs(lo[2]) < 1e-9 and np.allclose((lo[:2] + hi[:2]) / 2, 0, atol=0.05)
    if category != "table":
        assert any(p.joint for i in range(3) for p in LIB.get(category, i).parts)


def test_semantics_cover_drawers_doors_shelves():
    roles = {p.role for c in ("cabinet", "refrigerator") for i in range(10) for p in LIB.get(c, i).parts}
    assert roles == {"body", "drawer", "door", "shelf"}


@pytest.mark.parametrize("category", ALL_CATEGORIES)
def test_at_least_50_distinct_instances(category):
    lib = AssetLibrary()
    sizes = {tuple(np.round(lib.get(category, i).size, 5)) for i in range(50)}
    assert len(sizes) == 50


def test_same_inputs_same_asset_and_seed_changes_it():
    a, b = AssetLibrary().get("kettle", 5), AssetLibrary().get("kettle", 5)
    assert a.digest() == b.digest()
    assert AssetLibrary().get("kettle", 5, seed=1).digest() != a.digest()
    c1, c2 = AssetLibrary().get("cabinet", 4), AssetLibrary().get("cabinet", 4)
    assert c1.digest() == c2.digest() and c1.digest() != AssetLibrary().get("cabinet", 5).digest()


def test_exported_files_are_byte_identical(tmp_path):
    for category, index in (("mug", 3), ("washing_machine", 2)):
        d1 = export_asset(AssetLibrary().get(category, index), tmp_path / "a")
        d2 = export_asset(AssetLibrary().get(category, index), tmp_path / "b")
        files = sorted(p.relative_to(d1) for p in d1.rglob("*") if p.is_file())
        assert files and files == sorted(p.relative_to(d2) for p in d2.rglob("*") if p.is_file())
        for f in files:
            assert (d1 / f).read_bytes() == (d2 / f).read_bytes(), f


def test_determinism_across_processes():
    code = "from sim_datagen.assets import AssetLibrary as L; print(L().get('bowl', 7).digest())"
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env=dict(os.environ, PYTHONHASHSEED=seed)).stdout.strip() for seed in ("1", "2")}
    assert outs == {AssetLibrary().get("bowl", 7).digest()}


def test_sample_is_category_balanced_and_respects_split(monkeypatch):
    lib = AssetLibrary(pool_size=40)
    rng = np.random.default_rng(0)
    for split in SPLITS:                        # real draws: right split and kind
        for heavy in (False, True):
            for _ in range(3):
                a = lib.sample(rng, split, heavy)
                assert a.split == split and (a.kind == "articulated") == heavy
    picked = []                                 # balance: count (category, index) choices cheaply
    monkeypatch.setattr(lib, "get", lambda c, i, seed=0: picked.append((c, i)) or (c, i))
    for split in SPLITS:
        for heavy in (False, True):
            picked.clear()
            for _ in range(2000):
                lib.sample(rng, split, heavy)
            counts = {}
            for c, i in picked:
                assert shape_split(c, i) == split
                counts[c] = counts.get(c, 0) + 1
            expected = categories_for_split(split, heavy)
            assert set(counts) == set(expected)
            share = np.array(list(counts.values())) / 2000
            assert np.all(np.abs(share - 1 / len(expected)) < 0.04), counts
    assert set(categories_for_split("test_cat")) == TEST_CATEGORIES


def test_shape_split_is_about_75_25():
    frac = np.mean([shape_split("mug", i) == "train_cat_test_shape" for i in range(400)])
    assert 0.18 < frac < 0.32


def test_bad_input_is_a_value_error():
    with pytest.raises(ValueError, match="unknown category"):
        LIB.get("teapot", 0)
    with pytest.raises(ValueError, match=">= 0"):
        LIB.get("mug", -1)
    with pytest.raises(ValueError, match="unknown split"):
        LIB.sample(np.random.default_rng(0), "train", False)
    with pytest.raises(ValueError, match="articulated"):
        _ = LIB.get("mug", 0).parts


def test_urdf_variants(tmp_path):
    sapien = pytest.importorskip("sapien")
    a = AssetLibrary(cache_dir=tmp_path).get("cabinet", 2)
    full, col = ET.parse(a.urdf_path).getroot(), ET.parse(a.urdf_collision_only_path).getroot()
    assert col.findall("link/visual") == [] and len(full.findall("link/visual")) == len(a.parts)
    for mesh in full.findall("link/visual/geometry/mesh"):
        assert (a.urdf_path.parent / mesh.get("filename")).is_file()
    from sim_datagen.physics import make_scene
    scene = make_scene()
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    art = loader.load(str(a.urdf_collision_only_path))
    assert sorted(j.name for j in art.active_joints) == sorted(p.joint for p in a.parts if p.joint)
    limits = {j.name: tuple(np.asarray(j.limit).ravel()) for j in art.active_joints}
    for p in a.parts:
        if p.joint:
            assert np.allclose(limits[p.joint], p.limits, atol=1e-5)
    assert art.dof == len(limits) and isinstance(art, sapien.physx.PhysxArticulation)
