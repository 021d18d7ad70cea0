"""Stacking: where on the ground to put the acting object so the scene object rests on it.

Scene (built in reverse, as the reference code does):

1. the acting object (random yaw and scale) is dropped on a visible ground at the origin
   and must rest upright (its z axis within cos >= 1 - 1e-4 of world z);
2. the scene object (random yaw and scale) is dropped from 1 cm above the acting
   object's top, over a random point of the central ``drop_region`` of its footprint
   (up to ``drop_attempts`` drops from the resting acting object); a start collision, a
   scene that never rests, an acting object that tips, or no contact between the two
   after the last attempt discards the scene;
3. the scene is rebuilt with the ground and the scene object **held** (kinematic) at its
   settled pose, the acting object removed; that is what the camera scans.

Applicable and possible: ground points.  Trials: the **positive** candidate is the
ground point nearest (in x/y) to the acting object's settled box centre, with the acting
object at exactly its settled pose; **negatives** put the acting object (same
orientation and height) with its box centre over other ground points.  Every trial is
simulated the same way: the scene object is released and both bodies are watched for
``max_steps``; any motion above 1 deg or 1e-4 m labels the trial negative.  A start
overlap (> 1 mm) of the acting object with the scene object at the start is a failure;
their resting contact at the positive is not.
"""

from __future__ import annotations

import time

import numpy as np
import trimesh

from o2o_core.tasks import get_task

from .acting import cambase_box, pose_dict, spawn_item, start_root_pose
from .base import LABEL_GROUND, LABEL_ITEM, Discard, SceneInstance, TaskEnv, scan_points_world
from .checks import PoseWatch, all_asleep, contact_partners, quat_to_matrix, settle, touching, yaw_of


class StackingEnv(TaskEnv):
    task = "stacking"
    DEFAULTS = {
        "scene_scale_range": (0.8, 1.2),
        "upright_tolerance": 1e-4,       # 1 - cos(tilt) of the acting object
        "settle_still_steps": 5000,
        "settle_max_steps": 40000,
        "max_rot_deg": 1.0,
        "max_move": 1e-4,
        "max_steps": 20000,
        "positive_max_distance": 0.03,   # nearest ground point to the settled acting centre
        "ground_half_size": 0.75,        # half side (m) of the ground square the camera sees
        "drop_region": 0.5,              # scene object dropped over this central fraction of the acting top
        "drop_attempts": 3,              # drops of the scene object (from the resting acting object)
    }

    def _build(self, rng, split, acting=None, item=None, acting_yaw=None, acting_scale=None,
               item_yaw=None, item_scale=None):
        from sim_datagen.physics import add_ground, entity_world_meshes, make_scene

        cfg = self.config
        t0 = time.perf_counter()
        scene = make_scene()
        acting = acting if acting is not None else self.assets.sample(rng, split, heavy=False)
        a_yaw = float(rng.uniform(0, 2 * np.pi)) if acting_yaw is None else float(acting_yaw)
        a_scale = float(rng.uniform(*cfg["acting_scale_range"])) if acting_scale is None else float(acting_scale)
        item = item if item is not None else self.assets.sample(rng, split, heavy=False)
        i_yaw = float(rng.uniform(0, 2 * np.pi)) if item_yaw is None else float(item_yaw)
        i_scale = float(rng.uniform(*cfg["scene_scale_range"])) if item_scale is None else float(item_scale)

        act = spawn_item(scene, acting, [0, 0, 0.002], _yaw_q(a_yaw), a_scale, "acting")
        ok, _ = settle(scene, [act], cfg["settle_still_steps"], cfg["settle_max_steps"], use_sleep=cfg["use_sleep"])
        if not ok:
            return Discard("acting_never_settled")
        if not self._upright(act):
            return Discard("acting_not_upright")
        act_meshes = [m for m, _ in entity_world_meshes(act)]
        lo, hi = np.min([m.bounds[0] for m in act_meshes], 0), np.max([m.bounds[1] for m in act_meshes], 0)
        resting = scene.physx_system.pack()
        reasons = []
        for attempt in range(int(cfg["drop_attempts"])):
            if attempt:
                scene.remove_entity(obj)  # noqa: F821 - the previous attempt's drop
                scene.physx_system.unpack(resting)
                i_yaw = float(rng.uniform(0, 2 * np.pi))
            xy = (lo[:2] + hi[:2]) / 2 + rng.uniform(-0.5, 0.5, size=2) * cfg["drop_region"] * (hi[:2] - lo[:2])
            top = np.array([xy[0], xy[1], hi[2]])     # dropped from just above the acting object's top
            pos, quat = start_root_pose(get_task("placement"), item, i_yaw, i_scale, top, np.eye(4))
            obj = spawn_item(scene, item, pos, quat, i_scale, "scene-object")
            reason, steps = self._drop_scene_object(scene, act, obj)
            if reason is None:
                break
            reasons.append(reason)
        else:
            return Discard(reasons[-1])
        obj_pose, act_pose = obj.pose, act.pose
        settle_s = time.perf_counter() - t0

        # rebuild: ground + scene object held at its settled pose, acting object removed
        t1 = time.perf_counter()
        scene = make_scene(ground=False)
        add_ground(scene, 0.0).set_name("ground")
        obj = spawn_item(scene, item, obj_pose.p, obj_pose.q, i_scale, "scene-object", kinematic=True)
        side = 2 * float(cfg["ground_half_size"])
        ground_mesh = trimesh.creation.box(extents=[side, side, 0.02])
        ground_mesh.apply_translation([float(obj_pose.p[0]), float(obj_pose.p[1]), -0.01])
        meshes = [m for m, _ in entity_world_meshes(obj)]
        lo = np.min([m.bounds[0] for m in meshes], axis=0)
        hi = np.max([m.bounds[1] for m in meshes], axis=0)
        comp = next(c for c in obj.components if hasattr(c, "set_kinematic"))
        hold_pose = obj.pose

        def hold():
            comp.set_kinematic(True)
            obj.set_pose(hold_pose)

        meta = {"scene_category": item.category, "scene_index": item.index, "scene_seed": item.seed,
                "scene_scale": i_scale, "scene_pose": pose_dict(obj),
                "acting_category": acting.category, "acting_index": acting.index, "acting_seed": acting.seed,
                "acting_scale": a_scale,
                "acting_pose": {"p": [float(v) for v in act_pose.p], "q": [float(v) for v in act_pose.q]},
                "settle_steps": steps, "drop_attempts": attempt + 1}
        return SceneInstance(scene, [((ground_mesh,), LABEL_GROUND, "ground"), (obj, LABEL_ITEM, item.name)],
                             (lo + hi) / 2, scene.physx_system.pack(), seed=0, split=split, meta=meta,
                             timings={"settle": settle_s, "rebuild": time.perf_counter() - t1},
                             extras={"scene_entity": obj, "scene_body": comp, "acting": acting,
                                     "acting_scale": a_scale, "acting_pose": act_pose,
                                     "restore_hooks": [hold]})

    def _drop_scene_object(self, scene, act, obj):
        """Drop ``obj`` on ``act`` -> (None, steps) when they rest in contact, else (reason, steps)."""
        cfg = self.config
        scene.step()
        if contact_partners(scene, obj):
            return "scene_start_collision", 1
        ok, steps = settle(scene, [act, obj], cfg["settle_still_steps"], cfg["settle_max_steps"],
                           use_sleep=cfg["use_sleep"])
        if not ok:
            return "scene_never_settled", steps
        if not self._upright(act):
            return "acting_tipped", steps
        scene.step()
        if not touching(scene, obj, "acting"):
            return "no_contact", steps
        return None, steps

    def _upright(self, entity) -> bool:
        return quat_to_matrix(entity.pose.q)[2, 2] >= 1.0 - self.config["upright_tolerance"]

    # ------------------------------------------------------------------ trials
    def sample_trials(self, scene, scan, applicable, possible, rng, count: int, split: str):
        """The positive candidate (if a ground point lies under the acting object) plus
        random other ground points, ``count`` in all; the acting object is the scene's."""
        candidates = np.nonzero(np.asarray(possible, dtype=bool))[0]
        if len(candidates) == 0 or count <= 0:
            return []
        c2w = np.asarray(scan.cambase2world, dtype=np.float64)
        world = scan_points_world(scan)
        acting, a_scale = scene.extras["acting"], scene.extras["acting_scale"]
        settled = scene.extras["acting_pose"]
        q = np.asarray(settled.q, dtype=np.float64)
        centre = self._box_centre_world(acting, q, a_scale, settled.p, c2w)
        dist = np.linalg.norm(world[candidates, :2] - centre[:2], axis=1)
        best = int(candidates[int(np.argmin(dist))])
        trials = []
        yaw = yaw_of(q)
        if dist.min() <= self.config["positive_max_distance"]:
            trials.append(self.make_trial(scene, world[best], acting, yaw, a_scale, c2w, point_index=best,
                                          rng=rng, orientation=q, role="positive",
                                          acting_root=[float(v) for v in settled.p]))
        others = candidates[candidates != best]
        n_neg = int(count) - len(trials)
        if n_neg > 0 and len(others):
            for idx in rng.choice(others, size=n_neg, replace=len(others) < n_neg):
                root = np.asarray(settled.p, dtype=np.float64) + (world[idx] - centre) * np.array([1.0, 1.0, 0.0])
                trials.append(self.make_trial(scene, world[idx], acting, yaw, a_scale, c2w, point_index=int(idx),
                                              rng=rng, orientation=q, role="negative_candidate",
                                              acting_root=[float(v) for v in root]))
        return trials

    @staticmethod
    def _box_centre_world(acting, q, scale, root_p, c2w) -> np.ndarray:
        """World position of the acting object's cambase box centre at root position ``root_p``."""
        centre_cb, _ = cambase_box(acting, q, scale, c2w)
        return np.asarray(root_p, dtype=np.float64) + c2w[:3, :3] @ centre_cb

    def trial_at_root(self, scene, root_xy, c2w=None, rng=None):
        """A hand-built trial with the acting object's root at ``root_xy`` [2] (settled height)."""
        settled = scene.extras["acting_pose"]
        root = np.array([root_xy[0], root_xy[1], settled.p[2]], dtype=np.float64)
        q = np.asarray(settled.q, dtype=np.float64)
        return self.make_trial(scene, np.array([root[0], root[1], 0.0]), scene.extras["acting"], yaw_of(q),
                               scene.extras["acting_scale"], c2w, rng=rng, orientation=q, role="hand_built",
                               acting_root=root.tolist())

    def _simulate(self, scene, trial):
        cfg = self.config
        t0 = time.perf_counter()
        sim = scene.scene
        obj = scene.extras["scene_entity"]
        act = spawn_item(sim, trial.acting, trial.meta["acting_root"], trial.meta["orientation_wxyz"],
                         trial.scale, "acting")
        scene.extras["acting_entity"] = act
        meta = {"start_pose": pose_dict(act), "scene_start_pose": pose_dict(obj), "role": trial.meta.get("role")}
        t1 = time.perf_counter()
        sim.step()
        steps = 1
        # the scene object rests on the acting object at the positive: only overlap counts
        if contact_partners(sim, act, min_impulse_sq=None) - {"ground"}:
            meta["steps"] = steps
            return False, "start_collision", meta, {"spawn": t1 - t0, "simulate": time.perf_counter() - t1,
                                                     "steps": steps}
        body = scene.extras["scene_body"]
        body.set_kinematic(False)
        body.wake_up()
        obj_watch, act_watch = PoseWatch(obj), PoseWatch(act)
        label, reason = True, "stable"
        for i in range(int(cfg["max_steps"])):
            sim.step()
            steps += 1
            why = obj_watch.exceeded(cfg["max_rot_deg"], max_xyz=cfg["max_move"]) or \
                act_watch.exceeded(cfg["max_rot_deg"], max_xyz=cfg["max_move"])
            if why:
                label, reason = False, f"{why}"
                break
            if cfg["use_sleep"] and i % 100 == 99 and all_asleep(sim):
                break
        meta.update({"steps": steps, "final_pose": pose_dict(act), "scene_final_pose": pose_dict(obj)})
        return label, reason, meta, {"spawn": t1 - t0, "simulate": time.perf_counter() - t1, "steps": steps}


def _yaw_q(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
