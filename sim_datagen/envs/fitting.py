"""Fitting: put the acting object inside a drawer/shelf so every part still closes.

Scene: one fixed articulated heavy object with at least one movable part; each part is
opened with probability 1/2 (at least one is opened) to a random degree (a uniform
fraction of its range: the paper's "randomly opened").
Before use the scene is checked: the parts hold their start positions, and, without any
object, every part can be driven closed (else the scene is discarded: the asset blocks
itself).  Applicable: points below the heavy object's top minus 5 cm; possible: those
that face up (o2o_core.tasks).

Trial: the drop test of placement (:func:`~.drop.drop_test`, which also asks that the
object ends resting on the link under p), then the acting object is attached rigidly to
that link and every joint is driven to its closed position.  Success only if all joints
reach the closed position within 1e-4 (metres or radians) and stay there for
``close_still_steps`` (the reference's 5000) steps within ``close_max_steps``, and the
acting object then lies inside the closed object's volume (its whole box within the
heavy object's closed box, ``inside_tolerance``); a blocked door or drawer is a failure.

Fast path vs ``reference_mode``: the fast path stops closing early when the parts stall
while open (blocked: over an aligned ``close_stall_steps`` window, or a sliding
``close_stall_short_steps`` one, see :meth:`FittingEnv._stalled`), when too few steps are
left for 5000 closed ones, and as a success once everything sleeps with the parts closed;
parts may only sleep once closed.  The drop test does not step its scene once every body
sleeps (``skip_asleep_steps``).  ``reference_mode`` keeps every body awake and runs the
reference's loop (until 5000 closed steps or 20000 steps).
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from o2o_core.geometry.rotations import quat_wxyz_to_matrix
from o2o_core.tasks import task_masks

from .acting import collision_vertices, pose_dict, spawn_item, start_root_pose
from .base import LABEL_GROUND, LABEL_HEAVY, Discard, SceneInstance, TaskEnv
from .checks import all_asleep, body_under, contact_impulses, rigid_component, settle
from .drop import DROP_DEFAULTS, drop_test, shortcuts_on, trial_sleeping
from .heavy import (
    closed_positions,
    closing_targets,
    hold_joints,
    load_heavy,
    open_positions,
    world_bounds,
)


class FittingEnv(TaskEnv):
    task = "fitting"
    DEFAULTS = {
        **DROP_DEFAULTS,
        "open_probability": 0.5,
        "heavy_scale_range": (1.0, 1.0),
        "settle_still_steps": 5000,
        "settle_max_steps": 20000,
        "start_tolerance": 1e-3,       # parts must hold their start position (scene check)
        "close_tolerance": 1e-4,       # closed means within this of the closed position
        "close_still_steps": 5000,     # the reference's 5000 closed steps
        "close_max_steps": 20000,
        "close_overshoot": 0.02,       # closing drives aim this far past the closed limit
        "close_stall_steps": 2000,     # not closed and moved < stall_move over this many steps: blocked
        "close_stall_short_steps": 300,  # ... or over this many, any window ending on a multiple of
        "close_stall_every": 100,        # this many steps (sliding; see FittingEnv._stalled)
        "stall_move": 1e-4,
        "inside_tolerance": 5e-3,      # the acting object's box may poke out this far (m)
        "max_heavy_draws": 20,         # draws until a heavy asset with a movable part
    }

    # ------------------------------------------------------------------ scene
    def _build(self, rng, split, heavy=None, open_joints=None, open_fraction=None):
        """``heavy``/``open_joints`` (qpos indices or joint names)/``open_fraction`` (of each
        opened part's range, else uniform random) fix the choices (hand-built cases)."""
        from sim_datagen.physics import entity_world_meshes, make_scene

        cfg = self.config
        if heavy is None:
            for _ in range(int(cfg["max_heavy_draws"])):
                heavy = self.assets.sample(rng, split, heavy=True)
                if any(p.joint is not None for p in heavy.parts):
                    break
            else:
                return Discard("no_movable_part")
        elif not any(p.joint is not None for p in heavy.parts):
            raise ValueError(f"fitting needs an articulated asset with a movable part, got {heavy.name}")
        scene = make_scene(ground=False)
        scale = float(rng.uniform(*cfg["heavy_scale_range"]))
        art, link_labels = load_heavy(scene, heavy, scale)
        may_sleep = float(art.get_sleep_threshold())
        closed = closed_positions(heavy, art, scale)
        opened = open_positions(art, closed)
        dof = len(closed)
        if open_joints is None:
            open_mask = rng.uniform(size=dof) < cfg["open_probability"]
            if not open_mask.any():
                open_mask[int(rng.integers(dof))] = True
        else:
            names = [j.name for j in art.active_joints]
            open_mask = np.zeros(dof, dtype=bool)
            for joint in open_joints:     # qpos indices or joint names
                open_mask[names.index(joint) if isinstance(joint, str) else int(joint)] = True
        fractions = rng.uniform(size=dof) if open_fraction is None else np.full(dof, float(open_fraction))
        start = np.where(open_mask, closed + fractions * (opened - closed), closed)

        t0 = time.perf_counter()
        links = [link.entity for link in art.links[1:]]
        hold_joints(art, start)
        ok, _ = settle(scene, links, cfg["settle_still_steps"], cfg["settle_max_steps"],
                       extra_still=lambda: np.abs(art.qpos - start).max() < cfg["start_tolerance"],
                       use_sleep=cfg["use_sleep"])
        if not ok:
            return Discard("parts_do_not_hold")
        state = scene.physx_system.pack()
        close_to = closing_targets(closed, opened, cfg["close_overshoot"])
        ok, _ = self._drive_closed(scene, art, closed, close_to, may_sleep)
        if not ok:
            return Discard("parts_cannot_close")
        closed_bounds = world_bounds([m for m, _ in entity_world_meshes(art)])
        scene.physx_system.unpack(state)
        hold_joints(art, start, set_qpos=False)
        art.set_sleep_threshold(may_sleep)
        settle_s = time.perf_counter() - t0

        bounds = world_bounds([m for m, _ in entity_world_meshes(art)])
        meta = {"scene_category": heavy.category, "scene_index": heavy.index, "scene_seed": heavy.seed,
                "scene_scale": scale, "joint_qpos": [float(v) for v in start],
                "closed_qpos": [float(v) for v in closed], "open_mask": [bool(v) for v in open_mask],
                "open_fraction": [float(f) if m else 0.0 for f, m in zip(fractions, open_mask)]}
        return SceneInstance(
            scene, [(art, LABEL_HEAVY, heavy.name)], (bounds[0] + bounds[1]) / 2, state,
            seed=0, split=split, meta=meta, timings={"settle": settle_s},
            extras={"articulation": art, "link_labels": link_labels, "closed": closed, "start": start,
                    "close_to": close_to, "may_sleep": may_sleep, "closed_bounds": closed_bounds,
                    "min_z": -0.05, "top_z": float(bounds[1][2]),
                    "restore_hooks": [lambda: hold_joints(art, start, set_qpos=False),
                                      lambda: art.set_sleep_threshold(may_sleep)]})

    # ------------------------------------------------------------------ masks
    def masks(self, scene, scan):
        """Applicable: below the heavy top - 5 cm (cambase z); possible: and facing up."""
        top_cb = scene.extras["top_z"] - float(np.asarray(scan.cambase2world)[2, 3])
        return task_masks(self.task, scan.xyz, scan.normals,
                          ground=np.asarray(scan.label) == LABEL_GROUND, heavy_top_z=top_cb)

    # ------------------------------------------------------------------ trials
    def _simulate(self, scene, trial):
        cfg = self.config
        t0 = time.perf_counter()
        sim = scene.scene
        art = scene.extras["articulation"]
        c2w = np.asarray(trial.meta["cambase2world"])
        target = trial.meta.get("surface") or body_under(sim, trial.point_world)
        pos, quat = start_root_pose(self.spec, trial.acting, trial.yaw, trial.scale, trial.point_world, c2w)
        entity = spawn_item(sim, trial.acting, pos, quat, trial.scale, "acting")
        scene.extras["acting_entity"] = entity
        meta = {"start_pose": pose_dict(entity), "acting_category": trial.acting.category,
                "acting_index": trial.acting.index, "surface": target}
        t1 = time.perf_counter()
        with trial_sleeping(sim, entity, cfg):
            ok, reason, info = drop_test(sim, entity, cfg, scene.extras["min_z"], target)
            meta.update(info)
            if ok:
                ok, reason, close_info = self._close_with_object(sim, art, entity, target, scene.extras)
                meta.update(close_info)
        if ok and not self._inside(entity, trial, scene.extras["closed_bounds"]):
            ok, reason = False, "outside"
        meta["final_pose"] = pose_dict(entity)
        t2 = time.perf_counter()
        steps = meta["steps"] + meta.get("close_steps", 0)
        return ok, reason, meta, {"spawn": t1 - t0, "simulate": t2 - t1, "steps": steps}

    def _inside(self, entity, trial, closed_bounds) -> bool:
        """The acting object's world box lies within the heavy object's closed box."""
        pose = entity.pose
        verts = collision_vertices(trial.acting, trial.scale) @ quat_wxyz_to_matrix(pose.q).T + np.asarray(pose.p)
        tol = float(self.config["inside_tolerance"])
        return bool((verts.min(0) >= closed_bounds[0] - tol).all() and (verts.max(0) <= closed_bounds[1] + tol).all())

    def _close_with_object(self, sim, art, entity, target, extras):
        """Attach ``entity`` to the link it rests on (``target``, the link under p; else the
        link pushing hardest), drive all joints closed -> (ok, reason, info)."""
        import sapien

        links = {link.entity.name: link for link in art.links}
        if target in links:
            support = links[target]
        else:
            sim.step()
            touching = {name: imp for name, imp in contact_impulses(sim, entity).items() if name in links}
            if not touching:
                return False, "no_support", {"support_link": None}
            support = links[max(touching, key=touching.get)]
        rel = support.entity_pose.inv() * entity.pose
        drive = sim.create_drive(support.entity, rel, entity, sapien.Pose())
        for axis in "xyz":
            getattr(drive, f"set_limit_{axis}")(0.0, 0.0)
        drive.set_limit_twist(0.0, 0.0)
        drive.set_limit_cone(0.0, 0.0)
        if shortcuts_on(self.config):
            # welded to its link the object's own creep no longer matters, only the joints':
            # it may sleep as the parts do once closed (the drop test's threshold is 0)
            rigid_component(entity).set_sleep_threshold(extras["may_sleep"])
        ok, steps = self._drive_closed(sim, art, extras["closed"], extras["close_to"], extras["may_sleep"])
        info = {"support_link": support.name, "close_steps": steps}
        if ok:
            return True, "closed", info
        return False, "blocked", {**info, "final_qpos": [float(v) for v in art.qpos]}

    def _drive_closed(self, sim, art, closed, close_to, may_sleep: float) -> tuple[bool, int]:
        """Drive every joint towards ``close_to`` -> (all within tolerance of ``closed`` for
        ``close_still_steps``, steps).  Fast path only: stops early, as a failure, when the
        parts stall while open (:meth:`_stalled`), or, as a success, once everything sleeps
        with the parts closed."""
        cfg = self.config
        fast = shortcuts_on(cfg)
        # a driven part creeping to its target falls asleep short of it (PhysX sleeps on
        # low kinetic energy; drives do not wake it), so parts may only sleep once closed
        art.set_sleep_threshold(0.0)
        hold_joints(art, close_to, set_qpos=False)
        still = 0
        window = int(cfg["close_stall_steps"])
        short, every = int(cfg["close_stall_short_steps"]), int(cfg["close_stall_every"])
        if short % every:
            raise ValueError(f"close_stall_short_steps ({short}) must be a multiple of close_stall_every ({every})")
        tolerance = float(cfg["close_tolerance"])
        max_steps, still_steps = int(cfg["close_max_steps"]), int(cfg["close_still_steps"])
        physx_step = sim.physx_system.step
        mark = np.array(art.qpos)
        marks = deque([mark], maxlen=short // every + 1)     # qpos every ``every`` steps, oldest first
        for step in range(1, max_steps + 1):
            physx_step()
            qpos = art.qpos
            if np.abs(qpos - closed).max() < tolerance:
                if still == 0 and fast:
                    art.set_sleep_threshold(may_sleep)
                still += 1
                if still >= still_steps or (fast and still % 50 == 0 and all_asleep(sim)):
                    return True, step
            else:
                if still and fast:
                    art.set_sleep_threshold(0.0)
                still = 0
            if not fast:
                continue
            if step % every == 0:
                marks.append(np.array(qpos))
                if still == 0 and step >= short and self._stalled(qpos, marks[0]):
                    # creeping on at the stall's rate for every step left, a part this far
                    # from closed would still not get there (see _stalled)
                    creep = (max_steps - still_steps - step) / short * float(cfg["stall_move"])
                    if np.abs(qpos - closed).max() > creep:
                        return False, step
            if still == 0 and step > max_steps - still_steps:
                return False, step        # too late for still_steps closed steps: exact
            if step % window == 0:
                # open and (almost) not moving over a whole aligned window: the part is blocked
                if still == 0 and self._stalled(qpos, mark):
                    return False, step
                mark = qpos
        return False, max_steps

    def _stalled(self, qpos, before) -> bool:
        """Every joint moved less than ``stall_move`` since ``before`` [dof] (the parts are open).

        Why a stall decides "blocked".  The acting object is welded to its link, so each
        part with what it carries is one body on one joint, driven closed by a PD drive
        aimed ``close_overshoot`` past the closed position: free, a part reaches its limit
        still moving fast (in 71 generated closing trials every 100-step window before the
        parts closed moved at least 7e-3, 70x ``stall_move``; experiments/studies/fitting_close_margin.py,
        docs/PERFORMANCE.md).  All joints moving less
        than 1e-4 over ``close_stall_short_steps`` (300) steps means every body of the
        scene is held by contact against the drives; nothing else in the scene moves or
        can act on it, so it stays held.  The short rule also asks that the part be too far
        from closed to creep there, at that stall's rate, within the steps left for the
        reference's 5000 closed steps.  The 2000-step aligned windows of the earlier rule
        are still tested, so every trial that rule called blocked stays blocked; the short
        sliding window only finds the stall sooner.  Borderline cases:
        tests/datagen/test_env_fitting_stall.py.
        """
        return bool(np.abs(np.asarray(qpos) - before).max() < self.config["stall_move"])
