"""Placement: put the acting object stably on a cluttered heavy object (paper sec. 4.1).

Scene: a fixed heavy object of the split's heavy categories at the origin (one static
body when it has no movable parts), each part closed or opened to a random degree with
equal probability, then 0..``max_clutter`` (the paper's 15) clutter items (the split's
item categories) dropped one by one on random up-facing points of the heavy object that
are open to the sky, each left to settle.  An item that collides at its start is taken
out and the physics state before it restored (the step that found the collision has
already flung the items it hit), then tried at another point, up to ``clutter_tries``;
an item that falls off is removed.  The whole scene must come to rest (5000 still steps
within 20000), else the scene is discarded.

Trial: the acting object (random yaw and scale) starts with its cambase box centre at
p + r_T(O) (1 cm above p) and is released; :func:`~.drop.drop_test` decides, with the
scene body under p (:func:`~.checks.body_under`; a hand-built trial may name it in
``trial.meta['surface']``) as the surface the object must end resting on.
Applicable: every point; possible: up-facing points (o2o_core.tasks).
"""

from __future__ import annotations

import time

import numpy as np

from .acting import pose_dict, spawn_item, start_root_pose
from .base import LABEL_CLUTTER, LABEL_HEAVY, Discard, SceneInstance, TaskEnv
from .checks import all_asleep, body_under, contact_partners, settle
from .drop import DROP_DEFAULTS, drop_test, trial_sleeping
from .heavy import (
    closed_positions,
    exposed_up_samples,
    has_movable_part,
    hold_joints,
    load_heavy,
    load_static_heavy,
    open_positions,
    surface_below,
    world_bounds,
)

#: Below the heavy object's bottom by this much an object has fallen off.
FALL_MARGIN = 0.05
#: An invisible plane far below the heavy object catches fallen items so scenes can settle.
CATCH_PLANE_Z = -1.0


class PlacementEnv(TaskEnv):
    task = "placement"
    DEFAULTS = {
        **DROP_DEFAULTS,
        "max_clutter": 15,               # clutter count is uniform in [0, max_clutter] (paper: 0-15)
        "open_probability": 0.5,         # per part: opened to a random degree, else closed
        "clutter_drop_steps": 2000,      # steps after each clutter item (reference: 2000)
        "clutter_scale_range": (0.8, 1.2),
        # free space above a clutter drop point (m); inf: open to the sky, as the surfaces a
        # camera above the scene sees (an item dropped under a shelf mostly starts in collision)
        "clutter_clearance": float("inf"),
        "clutter_tries": 5,              # drop points tried per item before it is given up (start collision)
        "heavy_scale_range": (1.0, 1.0),
        "settle_still_steps": 5000,
        "settle_max_steps": 20000,
    }

    # ------------------------------------------------------------------ scene
    def _build(self, rng, split, heavy=None, clutter=None, joint_fractions=None):
        """``clutter``: None (random count), an int, or a list of hand-placed items
        ``{'asset': Asset, 'xy': [2], 'yaw': float, 'scale': float}`` (world x/y)."""
        from sim_datagen.physics import add_ground, entity_world_meshes, make_scene

        cfg = self.config
        scene = make_scene(ground=False)   # as the reference: nothing right below the heavy object
        add_ground(scene, CATCH_PLANE_Z).set_name("catch_plane")   # far below: fallen items come to rest
        heavy = heavy if heavy is not None else self.assets.sample(rng, split, heavy=True)
        scale = float(rng.uniform(*cfg["heavy_scale_range"]))
        articulated = heavy.spec is None or has_movable_part(heavy)
        if articulated:
            art, link_labels = load_heavy(scene, heavy, scale)
            closed = closed_positions(heavy, art, scale)
            opened = open_positions(art, closed)
            if joint_fractions is None:
                joint_fractions = [float(rng.uniform()) if rng.uniform() < cfg["open_probability"] else 0.0
                                   for _ in closed]
            qpos = closed + np.asarray(joint_fractions, dtype=np.float64) * (opened - closed)
            hold_joints(art, qpos)
            part_entities = [link.entity for link in art.links[1:]]
        else:                                   # no parts: a static body (wakes no clutter)
            art, link_labels = load_static_heavy(scene, heavy, scale)
            part_entities = []

        if clutter is None:
            clutter = int(rng.integers(cfg["max_clutter"] + 1))
        plan = clutter if isinstance(clutter, (list, tuple)) else [None] * int(clutter)
        min_z = -FALL_MARGIN * max(scale, 1.0)
        t_settle = time.perf_counter()
        items, removed = [], {"start_collision": 0, "fell": 0, "no_surface": 0}
        for i, fixed in enumerate(plan):
            surfaces = [m for m, _ in entity_world_meshes(art)]
            others = [m for item in items if item[0].pose.p[2] > min_z      # not the fallen ones
                      for m, _ in entity_world_meshes(item[0])]
            if fixed is None:
                asset = self.assets.sample(rng, split, heavy=False)
                yaw = float(rng.uniform(0, 2 * np.pi))
                s = float(rng.uniform(*cfg["clutter_scale_range"]))
                tries = int(cfg["clutter_tries"])
            else:
                asset, yaw, s = fixed["asset"], float(fixed.get("yaw", 0.0)), float(fixed.get("scale", 1.0))
                tries = 1
            entity = None
            for _ in range(tries):
                if fixed is None:
                    pts = exposed_up_samples(surfaces, 1, rng, min_clearance=cfg["clutter_clearance"],
                                             blockers=others)
                else:
                    pts = surface_below(surfaces + others, fixed["xy"])
                if len(pts) == 0:
                    removed["no_surface"] += 1
                    break
                pos, quat = start_root_pose(self.spec, asset, yaw, s, pts[0], np.eye(4))
                before = scene.physx_system.pack()
                entity = spawn_item(scene, asset, pos, quat, s, f"clutter-{i}")
                scene.step()
                if not contact_partners(scene, entity):
                    break
                # undo the step: resolving the overlap flings the items it hit (metres away)
                scene.remove_entity(entity)
                scene.physx_system.unpack(before)
                entity = None
                removed["start_collision"] += 1
            if entity is None:
                continue
            items.append((entity, asset, s))
            for step in range(1, int(cfg["clutter_drop_steps"]) + 1):
                scene.step()
                if cfg["use_sleep"] and step % 50 == 0 and all_asleep(scene):
                    break          # everything rests: the remaining steps would change nothing
        watch = [e for e, _, _ in items] + part_entities
        ok, steps = settle(scene, watch, cfg["settle_still_steps"], cfg["settle_max_steps"],
                           use_sleep=cfg["use_sleep"])
        settle_s = time.perf_counter() - t_settle
        if not ok:
            return Discard("scene_never_settled")
        kept = []
        for entity, asset, s in items:
            if entity.pose.p[2] < min_z:      # fell off: lies on the catch plane, touches nothing kept
                scene.remove_entity(entity)
                removed["fell"] += 1
            else:
                kept.append((entity, asset, s))

        bounds = world_bounds([m for m, _ in entity_world_meshes(art)])
        bodies = [(art, LABEL_HEAVY, heavy.name)] + [(e, LABEL_CLUTTER, e.name) for e, _, _ in kept]
        meta = {
            "scene_category": heavy.category, "scene_index": heavy.index, "scene_seed": heavy.seed,
            "scene_scale": scale, "joint_qpos": [float(v) for v in art.qpos] if articulated else [],
            "clutter": [{"category": a.category, "index": a.index, "scale": s, "pose": pose_dict(e)}
                        for e, a, s in kept],
            "clutter_removed": removed, "settle_steps": steps,
        }
        return SceneInstance(scene, bodies, (bounds[0] + bounds[1]) / 2, scene.physx_system.pack(),
                             seed=0, split=split, meta=meta, timings={"settle": settle_s},
                             extras={"heavy": art, "link_labels": link_labels,
                                     "min_z": min_z, "top_z": float(bounds[1][2])})

    # ------------------------------------------------------------------ trials
    def _simulate(self, scene, trial):
        t0 = time.perf_counter()
        c2w = np.asarray(trial.meta["cambase2world"])
        target = trial.meta.get("surface") or body_under(scene.scene, trial.point_world)
        pos, quat = start_root_pose(self.spec, trial.acting, trial.yaw, trial.scale, trial.point_world, c2w)
        entity = spawn_item(scene.scene, trial.acting, pos, quat, trial.scale, "acting")
        scene.extras["acting_entity"] = entity
        start = pose_dict(entity)
        t1 = time.perf_counter()
        with trial_sleeping(scene.scene, entity, self.config):
            ok, reason, info = drop_test(scene.scene, entity, self.config, scene.extras["min_z"], target)
        t2 = time.perf_counter()
        meta = {"start_pose": start, "final_pose": pose_dict(entity), "surface": target, **info,
                "acting_category": trial.acting.category, "acting_index": trial.acting.index}
        return ok, reason, meta, {"spawn": t1 - t0, "simulate": t2 - t1, "steps": info["steps"]}

