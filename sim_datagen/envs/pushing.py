"""Pushing: push the scene object forward >= 0.1 m, within 30 deg, without toppling.

Scene: one dynamic item (the split's item categories, random yaw and scale) standing on
an invisible ground at z = 0; it must come to rest (5000 still steps within 20000),
else the scene is discarded.  Applicable and possible: every point.

Trial: the acting object (random yaw and scale) starts with its cambase box centre at
p + r_T(O): r_x = -s_x/2 - 0.1 (behind p along the camera's horizontal forward axis),
r_z = s_z/2 + 0.02 (its bottom 2 cm above p).  It is kinematic (rotation locked, not
pushed back) and moves ``push_distance`` = 0.5 m along cambase +x at ``push_speed``,
then stays.  After the scene object comes to rest the push succeeds if the object moved
>= 0.1 m, in a direction within 30 deg of cambase +x, and its up axis stayed within the
reference's tolerance (cos >= 0.999) of where it was.  Any start contact is a failure.  A
scene object that has not come to rest after ``max_steps`` is judged "toppled" when its
up axis is off by more than that tolerance (the reference discarded it; toppled items
that roll or jitter on their side are exactly these), and otherwise discards the trial.

Every trial runs in a **fresh physics scene** holding the invisible ground and the scene
object at its settled pose, at rest (built in about a millisecond), not in the settled
scene restored from its snapshot: ``pack()``/``unpack()`` restore poses and velocities
but not PhysX's contact and friction caches, broad-phase pairs and solver ordering left
by the previous trial and by the removed pusher, so trials restored one after another
ended differently from the same trial in a rebuilt scene (final poses bit-identical in
only 19 of 60 trials, labels agreeing in 57 of 60).  A fresh scene has no history: the
trial is bit-identical whether it follows others or not, and whether the scene was
rebuilt from its seed or not.  ``reference_mode`` disables PhysX sleeping on the scene
object and the pusher and takes no shortcut.  The generator's shortcuts, each exact: the
pusher can no longer reach an untouched item (:meth:`PushingEnv._push`), the item sleeps
after a still step (:func:`reference_rest`), the item is tilted past the tolerance with
too little energy to stand up again (``upright_exit``, :mod:`.upright`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from o2o_core.geometry.rotations import quat_wxyz_to_matrix, yaw_to_quat_wxyz

from .acting import pose_dict, spawn_item, start_root_pose
from .base import LABEL_ITEM, Discard, SceneInstance, TaskEnv
from .checks import contact_partners, settle, tilt_cos


def _entity_collision_vertices(entity) -> np.ndarray:
    """[v, 3] vertices of an entity's convex collision shapes in its own frame (scaled)."""
    from .checks import rigid_component

    out = []
    for shape in rigid_component(entity).collision_shapes:
        local = shape.local_pose.to_transformation_matrix()
        v = np.asarray(shape.vertices, dtype=np.float64) * np.asarray(shape.scale, dtype=np.float64)
        out.append(v @ local[:3, :3].T + local[:3, 3])
    return np.concatenate(out)


def _boxes_meet(reach, done, end, margin: float) -> bool:
    """Does the pusher's box, swept from offset ``done`` to ``end`` [3] of its start box,
    come within ``margin`` of the scene object's box?  ``reach``: ((lo, hi) pusher at
    start, (lo, hi) object), world frame."""
    (plo, phi), (olo, ohi) = reach
    lo = plo + np.minimum(done, end) - margin
    hi = phi + np.maximum(done, end) + margin
    return bool(np.all(lo <= ohi) and np.all(olo <= hi))


def reference_rest(sim, entity, still_steps: int, max_steps: int, stop_when_asleep: bool = False,
                   decided=None, decided_every: int = 10) -> tuple[bool, int, bool]:
    """The reference code's rest rule after the push -> (rested, steps taken, decided).

    Still for one step: the horizontal position moved less than 1e-5 m (any of x, y; z is
    not watched) and the quaternion chord distance ``|q - q_prev| / pi * 180`` is below 1e-2
    (the reference's ``Quaternion.absolute_distance`` in "degrees"); rested after
    ``still_steps`` consecutive still steps, within ``max_steps``.  Without sleeping a
    resting body jitters along z by more than the 1e-5 m that :func:`settle` allows on
    every axis, which the reference does not look at.

    ``stop_when_asleep`` (the generator's path): a body PhysX has put to sleep after a
    still step has rested, exactly: a sleeping body keeps its pose, and after the push
    nothing is left that could wake it (the pusher stands still), so every later step
    would be still as well.  A body that rocks never falls asleep and runs the full rule.

    ``decided`` (the generator's path): a callable asked every ``decided_every`` steps;
    True stops the rule with ``decided`` set (rested False): the caller has proven the
    label whatever the remaining steps would do (:class:`~.upright.UprightBound`).
    """
    from .checks import rigid_component

    body = rigid_component(entity)
    step = sim.physx_system.step
    chord_limit = 1e-2 * math.pi / 180.0
    sqrt = math.sqrt
    every = max(1, int(decided_every))
    pose = body.entity_pose
    (x0, y0, _z), (a0, b0, c0, d0) = pose.p.tolist(), pose.q.tolist()
    still = 0
    for k in range(1, max_steps + 1):
        step()
        pose = body.entity_pose
        (x, y, _z), (a, b, c, d) = pose.p.tolist(), pose.q.tolist()
        # the chord test of the reference, as plain float arithmetic (same values as
        # sqrt(sum((q - q0) ** 2)), summed in the same order)
        diff = sqrt((a - a0) ** 2 + (b - b0) ** 2 + (c - c0) ** 2 + (d - d0) ** 2)
        flip = sqrt((a + a0) ** 2 + (b + b0) ** 2 + (c + c0) ** 2 + (d + d0) ** 2)
        ok = abs(x - x0) < 1e-5 and abs(y - y0) < 1e-5 and min(diff, flip) < chord_limit
        still = still + 1 if ok else 0
        if still >= still_steps or (stop_when_asleep and ok and body.is_sleeping):
            return True, k, False
        if decided is not None and k % every == 0 and decided():
            return False, k, True
        x0, y0, a0, b0, c0, d0 = x, y, a, b, c, d
    return False, max_steps, False


def _sleeping():
    from sim_datagen.physics import sleeping
    return sleeping


def add_ground_plane(scene, friction: float | None):
    """Collision-only ground at z = 0; ``friction`` (static = dynamic) overrides the default.

    The reference code created its ground without the 4.0/4.0 object material (SAPIEN
    0.8's scene default applied); with 4.0 a pushed object slides only when the push acts
    below ~1/8 of its width, so most pushes topple it.  Hence the option.
    """
    import sapien

    material = None
    if friction is not None:
        if not friction >= 0:
            raise ValueError(f"ground_friction must be >= 0, got {friction}")
        material = sapien.physx.PhysxMaterial(float(friction), float(friction), 0.01)
    ground = scene.add_ground(0.0, render=False, material=material)
    ground.set_name("ground")
    return ground


class PushingEnv(TaskEnv):
    task = "pushing"
    DEFAULTS = {
        "push_distance": 0.5,
        "push_speed": 0.5,            # m/s of the kinematic pusher
        "min_motion": 0.1,
        "max_direction_deg": 30.0,
        "min_up_cos": 0.999,          # reference: rotation_matrix[2, 2] >= 0.999
        "scene_scale_range": (0.8, 1.2),
        "settle_still_steps": 5000,
        "settle_max_steps": 20000,
        "max_steps": 20000,
        "ground_friction": None,      # None: the paper's 4.0 (the global default material)
        "reach_margin": 0.02,         # m: gap that counts as "the pusher may still touch" (early exit)
        "reach_check_every": 10,      # steps between the early exit's box tests (the untouched watch runs every step)
        # PhysX sleep threshold of the scene object in trials (SAPIEN's default 0.005 froze
        # items that keep rocking, which the reference, without sleeping, never saw at rest)
        "sleep_threshold": 1e-6,
        # fast path: stop the rest phase once the item is tilted past ``min_up_cos`` with too
        # little energy to stand up again (upright.py); heights in metres
        "upright_exit": True,
        "upright_penetration": 2e-3,
        "upright_margin": 3e-3,
        "upright_every": 50,          # steps between the exit's tests (it only ends the rest sooner)
    }

    def _build(self, rng, split, item=None, yaw: float | None = None, scale: float | None = None):
        from sim_datagen.physics import entity_world_meshes, make_scene

        cfg = self.config
        scene = make_scene(ground=False)
        add_ground_plane(scene, cfg["ground_friction"])       # invisible, at z = 0
        item = item if item is not None else self.assets.sample(rng, split, heavy=False)
        yaw = float(rng.uniform(0, 2 * np.pi)) if yaw is None else float(yaw)
        scale = float(rng.uniform(*cfg["scene_scale_range"])) if scale is None else float(scale)
        quat = yaw_to_quat_wxyz(yaw)
        entity = spawn_item(scene, item, [0.0, 0.0, 0.002], quat, scale, "scene-object")
        t0 = time.perf_counter()
        ok, steps = settle(scene, [entity], cfg["settle_still_steps"], cfg["settle_max_steps"],
                           use_sleep=cfg["use_sleep"])
        if not ok:
            return Discard("scene_never_settled")
        meshes = [m for m, _ in entity_world_meshes(entity)]
        lo = np.min([m.bounds[0] for m in meshes], axis=0)
        hi = np.max([m.bounds[1] for m in meshes], axis=0)
        meta = {"scene_category": item.category, "scene_index": item.index, "scene_seed": item.seed,
                "scene_scale": scale, "scene_yaw": yaw, "scene_pose": pose_dict(entity), "settle_steps": steps}
        return SceneInstance(scene, [(entity, LABEL_ITEM, item.name)], (lo + hi) / 2,
                             scene.physx_system.pack(), seed=0, split=split, meta=meta,
                             timings={"settle": time.perf_counter() - t0},
                             extras={"scene_entity": entity, "item": item, "scale": scale})

    def trial_scene(self, scene):
        """(fresh sapien scene, scene-object entity): the ground and the scene object at its
        settled pose with zero velocity, nothing else; the same for every trial of ``scene``."""
        from sim_datagen.physics import make_scene

        fresh = make_scene(ground=False)
        add_ground_plane(fresh, self.config["ground_friction"])
        settled = scene.extras["scene_entity"].pose
        target = spawn_item(fresh, scene.extras["item"], settled.p, settled.q, scene.extras["scale"], "scene-object")
        from .checks import rigid_component

        rigid_component(target).set_sleep_threshold(float(self.config["sleep_threshold"]))
        return fresh, target

    def _cleanup(self, scene) -> None:
        scene.extras.pop("acting_entity", None)        # it lives in the trial's own scene
        scene.extras.pop("trial_scene", None)

    def _simulate(self, scene, trial):
        cfg = self.config
        t0 = time.perf_counter()
        sim, target = self.trial_scene(scene)
        scene.extras["trial_scene"] = sim
        c2w = np.asarray(trial.meta["cambase2world"])
        forward = c2w[:3, 0].copy()
        forward[2] = 0.0
        forward /= np.linalg.norm(forward)
        pos, quat = start_root_pose(self.spec, trial.acting, trial.yaw, trial.scale, trial.point_world, c2w)
        pusher = spawn_item(sim, trial.acting, pos, quat, trial.scale, "acting", kinematic=True)
        scene.extras["acting_entity"] = pusher
        if cfg["reference_mode"]:
            _sleeping().never_sleep(target)
        start_obj = target.pose
        p0, q0 = np.array(start_obj.p, dtype=np.float64), np.array(start_obj.q, dtype=np.float64)
        meta = {"start_pose": pose_dict(pusher), "scene_start_pose": pose_dict(target),
                "push_direction_world": forward.tolist(), "acting_category": trial.acting.category,
                "acting_index": trial.acting.index}
        t1 = time.perf_counter()

        sim.step()
        steps = 1
        if contact_partners(sim, pusher):
            meta["steps"] = steps
            return False, "start_collision", meta, {"spawn": t1 - t0, "simulate": time.perf_counter() - t1,
                                                     "steps": steps}
        reference = bool(cfg["reference_mode"])
        pushed, missed = self._push(sim, pusher, pos, quat, forward, target, trial, early=not reference)
        steps += pushed
        if missed:
            # untouched, at rest, and out of the pusher's remaining reach: it stays where it is
            meta.update({"steps": steps, "final_pose": pose_dict(pusher), "scene_final_pose": pose_dict(target),
                         "early_exit": "pusher_cannot_reach"})
            label, reason, judged = self._judge(p0, q0, target.pose, forward)
            meta.update(judged)
            return label, reason, meta, {"spawn": t1 - t0, "simulate": time.perf_counter() - t1, "steps": steps}
        # the reference waited up to 20000 steps after the push for 5000 still steps; the
        # generator's path stops as soon as the item sleeps (exact: see reference_rest), or
        # once its energy keeps it tilted past the tolerance for good (exact: see upright.py)
        bound = None
        if not reference and cfg["upright_exit"]:
            from .upright import UprightBound

            bound = UprightBound(target, _entity_collision_vertices(target), q0, cfg["min_up_cos"],
                                 cfg["upright_penetration"], cfg["upright_margin"]).cannot_return
        rested, rest_steps, decided = reference_rest(sim, target, cfg["settle_still_steps"], cfg["max_steps"],
                                                     stop_when_asleep=not reference and cfg["use_sleep"],
                                                     decided=bound, decided_every=cfg["upright_every"])
        steps += rest_steps
        meta.update({"steps": steps, "final_pose": pose_dict(pusher), "scene_final_pose": pose_dict(target)})
        timings = {"spawn": t1 - t0, "simulate": time.perf_counter() - t1, "steps": steps}
        label, reason, judged = self._judge(p0, q0, target.pose, forward)
        meta.update(judged, rested=bool(rested))
        if decided:
            # tilted past the tolerance now and for good: "toppled", rested or not
            meta["early_exit"] = "cannot_return_upright"
            return label, reason, meta, timings
        if not rested and reason != "toppled":
            # still moving after max_steps and not (yet) off its upright: undecided
            return None, "scene_object_never_rested", meta, timings
        return label, reason, meta, timings

    def _push(self, sim, pusher, pos, quat, forward, target, trial, early: bool) -> tuple[int, bool]:
        """Move the kinematic pusher ``push_distance`` along ``forward`` -> (steps, missed).

        With ``early``, ``missed`` ends the push as soon as the outcome is decided: the scene
        object has not moved since the start (checked every step: more than 1e-5 m or
        0.01 deg ever ends the watch; that is monotone) and the pusher's box swept over the
        rest of its path, grown by ``reach_margin``, does not meet the object's box (tested
        every ``reach_check_every`` steps).  Nothing else can touch the object, so it stays
        at rest and the label is "too_short", as after the full push.
        """
        import sapien

        from .checks import PoseWatch

        cfg = self.config
        dt = sim.timestep
        n = max(1, int(round(cfg["push_distance"] / (cfg["push_speed"] * dt))))
        comp = next(c for c in pusher.components if hasattr(c, "set_kinematic_target"))
        q32 = np.asarray(quat, dtype=np.float32)
        offsets = np.outer(np.arange(1, n + 1) / n * cfg["push_distance"], forward)
        targets = (np.asarray(pos, dtype=np.float64) + offsets).astype(np.float32)
        watch = PoseWatch(target) if early else None
        reach = self._reach_boxes(pusher, target, trial, pos, quat) if early else None
        every = max(1, int(cfg["reach_check_every"]))
        step = sim.physx_system.step                  # what sim.step() calls, without its lookup
        set_target = comp.set_kinematic_target
        for k in range(n):
            if watch is not None:
                if watch.exceeded(0.01, max_xyz=1e-5):
                    watch = None                      # touched: the full push and rest decide
                elif k % every == 0 and not _boxes_meet(reach, offsets[k - 1] if k else np.zeros(3),
                                                       offsets[-1], cfg["reach_margin"]):
                    return k, True
            set_target(sapien.Pose(targets[k], q32))
            step()
        return n, False

    @staticmethod
    def _reach_boxes(pusher, target, trial, pos, quat):
        """World boxes (lo, hi) of the pusher at its start pose and of the scene object now."""
        from .acting import collision_vertices

        def box(vertices, q, p):
            pts = vertices @ quat_wxyz_to_matrix(q).T + np.asarray(p, dtype=np.float64)
            return pts.min(0), pts.max(0)

        pose = target.pose
        return (box(collision_vertices(trial.acting, trial.scale), quat, pos),
                box(_entity_collision_vertices(target), pose.q, pose.p))

    def _judge(self, p0, q0, final, forward):
        """(label, reason, info) from the scene object's start and final poses."""
        cfg = self.config
        motion = np.asarray(final.p, dtype=np.float64) - p0
        length = float(np.linalg.norm(motion))
        up_cos = tilt_cos(q0, final.q)
        cos_dir = float(motion @ forward / length) if length > 0 else -1.0
        info = {"motion": length, "direction_cos": cos_dir, "up_cos": up_cos}
        if up_cos < cfg["min_up_cos"]:
            return False, "toppled", info
        if length < cfg["min_motion"]:
            return False, "too_short", info
        if cos_dir < np.cos(np.radians(cfg["max_direction_deg"])):
            return False, "off_direction", info
        return True, "pushed", info
