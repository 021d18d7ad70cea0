"""PhysX sleeping switched off (the reference-faithful trial path)."""

import sapien

from sim_datagen.physics import load_articulated, load_item, make_scene
from sim_datagen.physics.sleeping import anything_asleep, disable_sleeping


def test_disable_sleeping_keeps_bodies_and_links_awake(lib):
    scene = make_scene()
    art = load_articulated(scene, lib.get("cabinet", 0))
    load_item(scene, lib.get("mug", 0), sapien.Pose([2.0, 0.0, 0.001]))
    for _ in range(400):
        scene.step()
    assert anything_asleep(scene)             # PhysX's default threshold: asleep after 200 steps
    assert disable_sleeping(scene) == 2       # the mug and the cabinet
    assert not anything_asleep(scene)
    for _ in range(1000):
        scene.step()
        assert not anything_asleep(scene)
    assert art.get_sleep_threshold() == 0.0
