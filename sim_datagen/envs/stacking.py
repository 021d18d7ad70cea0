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
   settled ("stacked") pose, the acting object removed; that is what the camera scans.

The scene counts only when the scene object needs the acting object (``require_support``):
in the support check (:meth:`StackingEnv.support_check`), a trial without an acting
object (the fresh trial scene: ground and the scene object released at its stacked pose),
the scene object must leave the trial's scene-object tolerances (``scene_max_move``,
``scene_max_rot_deg``) within ``support_steps`` steps.  A scene object that stays within
them stands by itself (it slid off and rests on the ground beside the acting object,
merely touching it, or it fell into an open container and stands on its bottom, a few
millimetres up): every trial that does not disturb it would succeed wherever the acting
object stands, so the scene is discarded as ``scene_stands_alone``.

Applicable and possible: ground points.  Trials (the paper's protocol): the query point
p is a scanned ground point drawn from a mixture of uniform-on-ground (weight
``1 - near_fraction``) and a Gaussian of standard deviation ``near_sigma`` around the
stacked acting object's box centre (weight ``near_fraction``), so that points under the
scene object, where positives lie, are drawn often enough.  The acting object keeps its
stacked orientation and height and is put **exactly at p**: its cambase box centre is over
p (``r_z = s_z/2``; p is the scan point itself, so the point stored with the trial is where
the object was).  The scene object starts at its stacked pose and is released.  Each trial
runs in a fresh physics scene (:meth:`StackingEnv.trial_scene`), so trials do not depend on
the ones before them.

Success, judged on the acting object as the paper states ("no big pose change"): no start
overlap (> 1 mm) with the scene object, and for all ``max_steps`` steps the acting object
stays within ``max_rot_deg`` (1 deg) and ``max_move`` (1e-4 m) of its start pose (the
reference code's thresholds).  The scene object only has to stay stacked: it fails the
trial once it leaves ``scene_max_move`` (5 mm) or ``scene_max_rot_deg`` (5 deg) of its
stacked pose, the placement task's stability tolerances.  Without that condition a trial
whose scene object simply falls past an acting object far away would count as a stack;
the reference code instead held the scene object to 1e-4 m too, which fails stacks whose
scene object settles by a fraction of a millimetre onto a support a few mm off.

Early exits: a failure is final the step it happens (both criteria are "ever left the
tolerance"); with ``use_sleep`` a trial whose bodies all sleep has succeeded (a sleeping
scene cannot move).  ``reference_mode`` disables PhysX sleeping on both bodies and runs
every one of the ``max_steps`` steps unless a failure ends it.
"""

from __future__ import annotations

import time

import numpy as np
import trimesh

from o2o_core.geometry.rotations import quat_wxyz_to_matrix, yaw_of_quat_wxyz, yaw_to_quat_wxyz
from o2o_core.tasks import get_task

from .acting import cambase_box, pose_dict, spawn_item, start_root_pose
from .base import LABEL_GROUND, LABEL_ITEM, Discard, SceneInstance, TaskEnv, scan_points_world
from .checks import PoseWatch, all_asleep, contact_partners, settle, touching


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
        "scene_max_move": 5e-3,          # the scene object must stay stacked: any axis (m) ...
        "scene_max_rot_deg": 5.0,        # ... and rotation (deg) from its stacked pose
        "near_fraction": 0.5,            # query points: weight of the Gaussian around the stacked position
        "near_sigma": 0.02,              # its standard deviation (m, horizontal)
        "ground_half_size": 0.75,        # half side (m) of the ground square the camera sees
        "drop_region": 0.5,              # scene object dropped over this central fraction of the acting top
        "drop_attempts": 3,              # drops of the scene object (from the resting acting object)
        # a stack counts only when the scene object leaves the scene tolerances above with the
        # acting object removed (the support check), within this many steps
        "require_support": True,
        "support_steps": 2000,
    }

    def _build(self, rng, split, acting=None, item=None, acting_yaw=None, acting_scale=None,
               item_yaw=None, item_scale=None, item_pose=None):
        """Hand-built cases fix the assets, yaws and scales; ``item_pose`` ((position [3],
        wxyz [4]) world) spawns the scene object there, once, instead of dropping it over
        the acting object (``item_yaw`` is then ignored); every check below still applies."""
        from sim_datagen.physics import entity_world_meshes, make_scene

        cfg = self.config
        t0 = time.perf_counter()
        scene = make_scene()
        acting = acting if acting is not None else self.assets.sample(rng, split, heavy=False)
        a_yaw = float(rng.uniform(0, 2 * np.pi)) if acting_yaw is None else float(acting_yaw)
        a_scale = float(rng.uniform(*cfg["acting_scale_range"])) if acting_scale is None else float(acting_scale)
        item = item if item is not None else self.assets.sample(rng, split, heavy=False)
        i_yaw = float(rng.uniform(0, 2 * np.pi)) if item_yaw is None else float(item_yaw)
        i_scale = float(rng.uniform(*cfg["scene_scale_range"])) if item_scale is None else float(item_scale)

        act = spawn_item(scene, acting, [0, 0, 0.002], yaw_to_quat_wxyz(a_yaw), a_scale, "acting")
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
            if item_pose is not None:
                pos, quat = item_pose
            obj = spawn_item(scene, item, pos, quat, i_scale, "scene-object")
            reason, steps = self._drop_scene_object(scene, act, obj)
            if reason is None:
                break
            reasons.append(reason)
            if item_pose is not None:
                return Discard(reason)
        else:
            return Discard(reasons[-1])
        obj_pose, act_pose = obj.pose, act.pose
        settle_s = time.perf_counter() - t0
        support = None
        if cfg["require_support"]:
            t_support = time.perf_counter()
            support = self.support_check(item, obj_pose, i_scale)
            support["seconds"] = time.perf_counter() - t_support
            if not support["supported"]:
                return Discard("scene_stands_alone")

        # rebuild: ground + scene object held at its settled pose, acting object removed
        t1 = time.perf_counter()
        scene, obj, comp = self._held_scene(item, obj_pose, i_scale)
        side = 2 * float(cfg["ground_half_size"])
        ground_mesh = trimesh.creation.box(extents=[side, side, 0.02])
        ground_mesh.apply_translation([float(obj_pose.p[0]), float(obj_pose.p[1]), -0.01])
        meshes = [m for m, _ in entity_world_meshes(obj)]
        lo = np.min([m.bounds[0] for m in meshes], axis=0)
        hi = np.max([m.bounds[1] for m in meshes], axis=0)
        extras = {"scene_entity": obj, "scene_body": comp, "acting": acting, "acting_scale": a_scale,
                  "acting_pose": act_pose, "hold_pose": obj.pose, "item": item, "item_scale": i_scale}

        def hold():
            comp.set_kinematic(True)
            obj.set_pose(extras["hold_pose"])

        extras["restore_hooks"] = [hold]

        meta = {"scene_category": item.category, "scene_index": item.index, "scene_seed": item.seed,
                "scene_scale": i_scale, "scene_pose": pose_dict(obj),
                "acting_category": acting.category, "acting_index": acting.index, "acting_seed": acting.seed,
                "acting_scale": a_scale,
                "acting_pose": {"p": [float(v) for v in act_pose.p], "q": [float(v) for v in act_pose.q]},
                "settle_steps": steps, "drop_attempts": attempt + 1}
        timings = {"settle": settle_s, "rebuild": time.perf_counter() - t1}
        if support is not None:
            meta["support"] = {"reason": support["reason"], "steps": support["steps"]}
            timings["support"] = support["seconds"]
        return SceneInstance(scene, [((ground_mesh,), LABEL_GROUND, "ground"), (obj, LABEL_ITEM, item.name)],
                             (lo + hi) / 2, scene.physx_system.pack(), seed=0, split=split, meta=meta,
                             timings=timings, extras=extras)

    def support_check(self, item, pose, scale: float) -> dict:
        """Does the scene object need the acting object?  ``item`` (asset) at world ``pose``
        (its stacked pose, a ``sapien.Pose``) with uniform ``scale``.

        A trial without an acting object: in a fresh trial scene (:meth:`_held_scene`) the
        scene object is released at ``pose`` and watched by the trial's own scene-object
        rule (:meth:`_watch`: ``scene_max_move``, ``scene_max_rot_deg``) for up to
        ``support_steps`` steps; with ``use_sleep`` it ends early once the object sleeps
        (a sleeping body keeps its pose), ``reference_mode`` keeps it awake.  Returns
        ``{"supported": bool, "reason": "scene_moved" | "scene_rotated" | "stable",
        "steps": int}``: supported when the object left the tolerances (it fell or tipped
        without the acting object).
        """
        cfg = self.config
        reference = bool(cfg["reference_mode"])
        sim, obj, body = self._held_scene(item, pose, scale)
        body.set_kinematic(False)
        if reference:
            from sim_datagen.physics.sleeping import never_sleep

            never_sleep(body)
        body.wake_up()
        label, reason, steps = self._watch(sim, None, obj, 0, early_sleep=cfg["use_sleep"] and not reference,
                                           max_steps=int(cfg["support_steps"]))
        return {"supported": label is False, "reason": reason, "steps": steps}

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
        return quat_wxyz_to_matrix(entity.pose.q)[2, 2] >= 1.0 - self.config["upright_tolerance"]

    # ------------------------------------------------------------------ trials
    def sample_trials(self, scene, scan, applicable, possible, rng, count: int, split: str):
        """``count`` trials at distinct possible (ground) points drawn from the mixture
        :meth:`query_weights`; the acting object is the scene's, at its stacked
        orientation and height, its box centre over the drawn point."""
        candidates = np.nonzero(np.asarray(possible, dtype=bool))[0]
        if len(candidates) == 0 or count <= 0:
            return []
        c2w = np.asarray(scan.cambase2world, dtype=np.float64)
        world = scan_points_world(scan)
        weights = self.query_weights(scene, world[candidates], c2w)
        size = int(count)
        picked = rng.choice(candidates, size=size, replace=len(candidates) < size, p=weights)
        return [self.trial_at_point(scene, world[idx], c2w, point_index=int(idx), rng=rng) for idx in picked]

    def query_weights(self, scene, points_world, c2w) -> np.ndarray:
        """[k] sampling probabilities of ground points ``points_world`` [k, 3]:
        ``(1 - near_fraction) / k`` plus ``near_fraction`` times a horizontal Gaussian
        (std ``near_sigma``) around the stacked acting object's box centre, normalised over
        the k points (a plain uniform draw where that Gaussian is zero on every point)."""
        cfg = self.config
        frac, sigma = float(cfg["near_fraction"]), float(cfg["near_sigma"])
        if not 0.0 <= frac <= 1.0:
            raise ValueError(f"near_fraction must lie in [0, 1], got {frac}")
        if not sigma > 0:
            raise ValueError(f"near_sigma must be > 0 (m), got {sigma}")
        k = len(points_world)
        d2 = np.sum((np.asarray(points_world)[:, :2] - self.stacked_centre(scene, c2w)[:2]) ** 2, axis=1)
        near = np.exp(-0.5 * d2 / sigma**2)
        total = float(near.sum())
        if total <= 0.0:
            return np.full(k, 1.0 / k)
        w = (1.0 - frac) / k + frac * near / total
        return w / w.sum()

    def stacked_centre(self, scene, c2w=None) -> np.ndarray:
        """[3] world position of the acting object's cambase box centre at its stacked pose."""
        c2w = np.eye(4) if c2w is None else np.asarray(c2w, dtype=np.float64)
        settled = scene.extras["acting_pose"]
        centre_cb, _ = cambase_box(scene.extras["acting"], np.asarray(settled.q, dtype=np.float64),
                                   scene.extras["acting_scale"], c2w)
        return np.asarray(settled.p, dtype=np.float64) + c2w[:3, :3] @ centre_cb

    def trial_at_point(self, scene, point_world, c2w=None, point_index: int = -1, rng=None):
        """A trial with the acting object (stacked orientation and height) whose cambase box
        centre lies over ground point ``point_world`` [3] (x, y exact; z is the stacked height)."""
        c2w = np.eye(4) if c2w is None else np.asarray(c2w, dtype=np.float64)
        settled = scene.extras["acting_pose"]
        q = np.asarray(settled.q, dtype=np.float64)
        point = np.asarray(point_world, dtype=np.float64)
        centre = self.stacked_centre(scene, c2w)
        root = np.asarray(settled.p, dtype=np.float64) + (point - centre) * np.array([1.0, 1.0, 0.0])
        offset = float(np.linalg.norm(point[:2] - centre[:2]))
        return self.make_trial(scene, point, scene.extras["acting"], yaw_of_quat_wxyz(q), scene.extras["acting_scale"], c2w,
                               point_index=point_index, rng=rng, orientation=q, acting_root=root.tolist(),
                               stack_offset=offset)

    def trial_scene(self, scene):
        """(fresh sapien scene, scene-object entity, its body): the visible ground and the
        scene object held (kinematic) at ``extras['hold_pose']``, nothing else.

        Trials run there, not in the scanned scene restored from its snapshot: PhysX keeps
        contact caches and solver order that ``unpack()`` does not reset, and a trial run
        after others in a restored scene could end differently from the same trial in a
        rebuilt one (seen: a stack judged stable after a rebuild, "acting_moved" after 17
        earlier trials).  A fresh scene makes every trial independent of the others.
        """
        return self._held_scene(scene.extras["item"], scene.extras["hold_pose"], scene.extras["item_scale"])

    @staticmethod
    def _held_scene(item, pose, scale: float):
        """(new sapien scene, scene-object entity, its body): the visible ground and ``item``
        (uniform ``scale``) held kinematic at world ``pose``, nothing else."""
        from sim_datagen.physics import add_ground, make_scene

        fresh = make_scene(ground=False)
        add_ground(fresh, 0.0).set_name("ground")
        obj = spawn_item(fresh, item, pose.p, pose.q, scale, "scene-object", kinematic=True)
        return fresh, obj, next(c for c in obj.components if hasattr(c, "set_kinematic"))

    def _cleanup(self, scene) -> None:
        scene.extras.pop("acting_entity", None)        # it lives in the trial's own scene
        scene.extras.pop("trial_scene", None)

    def _simulate(self, scene, trial):
        cfg = self.config
        reference = bool(cfg["reference_mode"])
        t0 = time.perf_counter()
        sim, obj, body = self.trial_scene(scene)
        scene.extras["trial_scene"] = sim
        act = spawn_item(sim, trial.acting, trial.meta["acting_root"], trial.meta["orientation_wxyz"],
                         trial.scale, "acting")
        scene.extras["acting_entity"] = act
        meta = {"start_pose": pose_dict(act), "scene_start_pose": pose_dict(obj),
                "stack_offset": trial.meta.get("stack_offset")}
        t1 = time.perf_counter()
        sim.step()
        steps = 1
        # the scene object rests on the acting object at the stacked position: only overlap counts
        if contact_partners(sim, act, min_impulse_sq=None) - {"ground"}:
            meta["steps"] = steps
            return False, "start_collision", meta, {"spawn": t1 - t0, "simulate": time.perf_counter() - t1,
                                                     "steps": steps}
        body.set_kinematic(False)
        if reference:
            from sim_datagen.physics.sleeping import never_sleep

            never_sleep(body)
            never_sleep(act)
        body.wake_up()
        label, reason, steps = self._watch(sim, act, obj, steps, early_sleep=cfg["use_sleep"] and not reference)
        meta.update({"steps": steps, "final_pose": pose_dict(act), "scene_final_pose": pose_dict(obj)})
        return label, reason, meta, {"spawn": t1 - t0, "simulate": time.perf_counter() - t1, "steps": steps}

    def _watch(self, sim, act, obj, steps: int, early_sleep: bool, max_steps: int | None = None):
        """Step and check every step -> (label, reason, steps): the acting object within
        (``max_rot_deg``, ``max_move``) and the scene object within (``scene_max_rot_deg``,
        ``scene_max_move``) of their start poses for ``max_steps`` (default the config's)
        steps.  ``act`` None: the scene object alone (the support check)."""
        cfg = self.config
        act_watch, obj_watch = (PoseWatch(act) if act is not None else None), PoseWatch(obj)
        rot, move = cfg["max_rot_deg"], cfg["max_move"]
        scene_rot, scene_move = cfg["scene_max_rot_deg"], cfg["scene_max_move"]
        step = sim.physx_system.step                  # what sim.step() calls, without its lookup
        for i in range(int(cfg["max_steps"] if max_steps is None else max_steps)):
            step()
            steps += 1
            why = act_watch.exceeded(rot, max_xyz=move) if act_watch is not None else None
            if why:
                return False, f"acting_{why}", steps
            why = obj_watch.exceeded(scene_rot, max_xyz=scene_move)
            if why:
                return False, f"scene_{why}", steps
            if early_sleep and i % 100 == 99 and all_asleep(sim):
                break
        return True, "stable", steps

