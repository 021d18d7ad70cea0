"""sim_datagen.physics: scene settings, loaders, world meshes (the asset interface in SAPIEN)."""

import numpy as np
import pytest

sapien = pytest.importorskip("sapien")

from sim_datagen.assets import AssetLibrary
from sim_datagen.physics import entity_world_meshes, load_articulated, load_item, make_scene
from sim_datagen.physics import scene as scene_module

LIB = AssetLibrary()


def test_make_scene_uses_the_paper_settings():
    scene = make_scene()
    assert scene.timestep == pytest.approx(1 / 500)
    mat = sapien.physx.get_default_material()
    assert (mat.static_friction, mat.dynamic_friction, mat.restitution) == pytest.approx((4.0, 4.0, 0.01))
    assert sapien.physx.get_body_config().solver_position_iterations == scene_module.POSITION_ITERATIONS == 20
    assert [e.name for e in scene.entities] == ["ground"]
    assert make_scene(ground=False).entities == []
    with pytest.raises(ValueError):
        make_scene(timestep=0)


def test_load_item_mass_scale_and_world_meshes():
    scene = make_scene()
    mug = LIB.get("mug", 1)
    e = load_item(scene, mug, sapien.Pose([1.0, 2.0, 0.5]), scale=2.0)
    body = e.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)
    assert body.mass == pytest.approx(mug.mass * 8, rel=0.02)
    (mesh, name), = entity_world_meshes(e)
    assert name == mug.name
    assert np.allclose(mesh.extents, mug.size * 2, atol=1e-6)
    assert np.allclose(mesh.bounds[0], [1.0 - mug.size[0], 2.0 - mug.size[1], 0.5], atol=1e-6)
    static = load_item(scene, mug, sapien.Pose([3, 0, 0]), fixed=True)
    assert static.find_component_by_type(sapien.physx.PhysxRigidStaticComponent) is not None
    kin = load_item(scene, mug, sapien.Pose([4, 0, 0.2]), kinematic=True)
    for _ in range(50):
        scene.step()
    assert kin.pose.p[2] == pytest.approx(0.2)
    with pytest.raises(ValueError, match="scale"):
        load_item(scene, mug, sapien.Pose(), scale=-1)
    with pytest.raises(ValueError, match="item"):
        load_item(scene, LIB.get("safe", 0), sapien.Pose())


def test_load_articulated_links_joints_and_world_meshes():
    scene = make_scene()
    cab = LIB.get("cabinet", 2)
    art = load_articulated(scene, cab, sapien.Pose([0.5, 0, 0]), scale=1.5)
    assert {l.name for l in art.links} == {p.link for p in cab.parts}
    assert sorted(j.name for j in art.active_joints) == sorted(p.joint for p in cab.parts if p.joint)
    assert np.allclose(art.qpos, 0)
    meshes = entity_world_meshes(art)
    assert {n for _, n in meshes} == {p.link for p in cab.parts}
    pts = np.concatenate([m.vertices for m, _ in meshes])
    lo, hi = cab.spec.bounds()
    assert np.allclose(pts.min(0), lo * 1.5 + [0.5, 0, 0], atol=1e-4)
    assert np.allclose(pts.max(0), hi * 1.5 + [0.5, 0, 0], atol=1e-4)
    # opening a drawer moves its meshes along +x by exactly q (scaled limits)
    drawer = next(p for p in cab.parts if p.role == "drawer")
    names = [j.name for j in art.active_joints]
    q = np.zeros(art.dof, dtype=np.float32)
    q[names.index(drawer.joint)] = 0.1
    art.set_qpos(q)
    moved = np.concatenate([m.vertices for m, n in entity_world_meshes(art) if n == drawer.link])
    before = np.concatenate([m.vertices for m, n in meshes if n == drawer.link])
    assert np.allclose(moved - before, [0.1, 0, 0], atol=1e-5)
    upper = dict(zip(names, art.qlimits[:, 1]))[drawer.joint]
    assert upper == pytest.approx(drawer.limits[1] * 1.5, rel=1e-5)
    with pytest.raises(ValueError, match="articulated"):
        load_articulated(scene, LIB.get("mug", 0), sapien.Pose())
