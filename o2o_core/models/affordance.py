"""The O2O-Afford network (``ours``), its ablation and the baselines behind one interface.

Inputs are in cambase (z up, metres).  The network zero-centres them itself:

- the scene by the centre of its axis-aligned box ((min + max) / 2, as the reference
  evaluation code does; a box centre is robust to how densely each part is scanned,
  unlike the centroid);
- the acting object by the centre of its box.

Object kernel at a query/seed point p (all in the centred scene frame):
``o_j + r_T(O) + p`` with o_j the box-centred object points and r_T(O) the task offset
``o2o_core.tasks.get_task(task).start_offset(box size)`` — the object's bottom (for
pushing its back face, 10 cm behind) sits at p, exactly the start pose of the trial.

Data flow for ``ours`` (B clouds, n scene points, m object points, q queries, f = 128):

    F_S = Enc_scene(S)                [B, n, f]
    F_O, F_g = Enc_object(O)          [B, m, f], [B, f]
    F_S|O,p = eq.1(F_S at kernel)     [B, q, m, f]
    F_SO|p = Conv_object(F_S|O,p, F_O)  [B, q, 128]
    logit = Dec_critic([F_S(p), F_g, F_SO|p])   [B, q]

Grouped batches (training): B scenes with q queries each and U distinct acting objects
[U, m, 3], ``object_index`` [B, q] naming each query's object: each encoder runs once per
scene / object, the per-query parts batched (``forward(..., object_index=...)``).

Methods: ``ablated`` drops F_SO|p; ``b-posnor`` replaces F_S by (position, normal);
``b-bbox`` replaces Enc_object by the 6-d box (baselines.py); ``b-3branch`` uses
[max_n F_S, F_g, MLP(p)], no correlation.
"""

from __future__ import annotations

import torch
from torch import nn

from o2o_core.presets import Preset, get_preset

from ..geometry.boxes import box_center_and_size, box_centred
from ..methods import METHODS
from ..ops import farthest_point_sample, gather_points, idw_weights, interpolate_features
from ..tasks import get_task
from .baselines import BoxObjectEncoder, PosNorSceneEncoder, SeedPositionBranch
from .heads import Critic, ObjectKernelConv
from .inputs import check_cloud, check_object_index, check_query
from .pointnet2 import ObjectEncoder, SceneEncoder

#: Bumped when a change makes old checkpoints incompatible.
MODEL_VERSION = 1


class AffordanceModel(nn.Module):
    """One affordance network; see the module docstring.  Build it with ``build_model``."""

    def __init__(self, method: str = "ours", preset: str | Preset = "small", task: str = "placement"):
        super().__init__()
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
        self.method = method
        self.preset = get_preset(preset)
        self.task = get_task(task).name
        p, f = self.preset, self.preset.feat_dim
        if method == "b-posnor":
            self.scene_encoder = PosNorSceneEncoder()
        else:
            self.scene_encoder = SceneEncoder(p.scene_npoints, p.scene_radii, p.scene_nsample, f, p.idw_t,
                                              p.grouping)
        correlate = method not in ("ablated", "b-3branch")
        if method == "b-bbox":
            self.object_encoder = BoxObjectEncoder(f)
        else:
            self.object_encoder = ObjectEncoder(p.object_npoints, p.object_radii, p.object_nsample, f, p.idw_t,
                                                per_point=correlate, grouping=p.grouping)
        fs, fo, fg = self.scene_encoder.out_dim, self.object_encoder.out_dim, self.object_encoder.global_dim
        self.kernel_conv = ObjectKernelConv(fs, fo) if correlate else None
        self.seed_branch = SeedPositionBranch(f) if method == "b-3branch" else None
        critic_in = fs + fg + (self.kernel_conv.out_dim if self.kernel_conv is not None else 0)
        critic_in += self.seed_branch.out_dim if self.seed_branch is not None else 0
        self.critic = Critic(critic_in, hidden=f)

    # ------------------------------------------------------------------ helpers
    @property
    def config(self) -> dict:
        """JSON-able description: method, preset sizes, task, version."""
        return {"method": self.method, "preset": self.preset.to_dict(), "task": self.task,
                "model_version": MODEL_VERSION}

    @staticmethod
    def scene_center(scene_xyz: torch.Tensor) -> torch.Tensor:
        """Centre used to zero-centre the scene: its box centre, [B, n, 3] -> [B, 1, 3]."""
        return box_center_and_size(scene_xyz)[0].unsqueeze(1)

    def kernel_points(self, object_xyz: torch.Tensor) -> torch.Tensor:
        """Box-centred kernel points [B, m', 3] of the object [B, m, 3] (m' = m, or 26 for b-bbox)."""
        centred = box_centred(object_xyz)
        if isinstance(self.object_encoder, BoxObjectEncoder):
            return self.object_encoder.kernel_points(centred)
        return centred

    def object_offset(self, object_xyz: torch.Tensor) -> torch.Tensor:
        """Task offset r_T(O) [B, 3] from the object's box size."""
        return get_task(self.task).start_offset(box_center_and_size(object_xyz)[1])

    def kernel_base(self, object_xyz: torch.Tensor) -> torch.Tensor:
        """Object kernel for a seed at the origin, ``o_j - c_box + r_T(O)``: [B, m, 3] -> [B, m', 3]."""
        return self.kernel_points(object_xyz) + self.object_offset(object_xyz).unsqueeze(1)

    def kernel_at(self, object_xyz: torch.Tensor, seeds: torch.Tensor) -> torch.Tensor:
        """Object kernel moved to each seed: object [B, m, 3], seeds [B, q, 3] -> [B, q, m', 3]."""
        return self.kernel_base(object_xyz).unsqueeze(1) + seeds.unsqueeze(2)

    # ------------------------------------------------------------------ encoders
    def encode_scene(self, scene_xyz: torch.Tensor, scene_normals: torch.Tensor | None = None) -> torch.Tensor:
        """F_S [B, n, f_s] of the scene [B, n, 3] (normals [B, n, 3]: needed by b-posnor only)."""
        scene_xyz = check_cloud("scene_xyz", scene_xyz)
        centred = scene_xyz - self.scene_center(scene_xyz)
        if isinstance(self.scene_encoder, PosNorSceneEncoder):
            if scene_normals is None:
                raise ValueError("method b-posnor needs scene_normals")
            scene_normals = check_cloud("scene_normals", scene_normals, *scene_xyz.shape[:2])
            return self.scene_encoder(centred, scene_normals)
        return self.scene_encoder(centred)

    def encode_object(self, object_xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(F_O [B, m', f_o], F_g [B, f]) of the acting object [B, m, 3].

        m' = m, or 26 box-lattice points for b-bbox; f_o = 0 for ablated and b-3branch.
        """
        object_xyz = check_cloud("object_xyz", object_xyz)
        return self.object_encoder(box_centred(object_xyz))

    # ------------------------------------------------------------------ correlation + critic
    def score(self, scene_xyz: torch.Tensor, scene_feats: torch.Tensor, object_xyz: torch.Tensor,
              object_feats: torch.Tensor, object_global: torch.Tensor, query_idx: torch.Tensor,
              object_index: torch.Tensor | None = None) -> torch.Tensor:
        """Logits [B, q] at scene points ``query_idx`` [B, q] from precomputed encodings.

        scene_xyz [B, n, 3] (raw cambase, re-centred here), scene_feats [B, n, f_s],
        object_xyz [U, m, 3], object_feats [U, m', f_o], object_global [U, f_g].
        ``object_index`` [B, q] long picks, for every query, the acting object (a row of
        the U objects) it is scored with (grouped batches: one scene, several trials);
        None means U = B and row b's queries all use object b.
        """
        b, n = scene_xyz.shape[:2]
        query_idx = check_query(query_idx, b, n)
        q = query_idx.shape[1]
        if object_index is not None:
            object_index = check_object_index(object_index, b, q, object_xyz.shape[0])
        elif object_xyz.shape[0] != b:
            raise ValueError(f"object_xyz has {object_xyz.shape[0]} clouds for {b} scenes; pass object_index")

        def per_query(x: torch.Tensor) -> torch.Tensor:
            """Object rows [U, ...] -> per query [B, q, ...] (broadcast view without object_index)."""
            if object_index is None:
                return x.unsqueeze(1).expand(b, q, *x.shape[1:])
            return x[object_index]

        centred = scene_xyz - self.scene_center(scene_xyz)
        seeds = gather_points(centred, query_idx)                               # [B, q, 3]
        parts = []
        if self.seed_branch is not None:
            parts.append(scene_feats.max(dim=1).values.unsqueeze(1).expand(b, q, -1))
        else:
            parts.append(gather_points(scene_feats, query_idx))                 # F_S(p)
        parts.append(per_query(object_global))                                  # F_g
        if self.kernel_conv is not None:
            kernel = per_query(self.kernel_base(object_xyz)) + seeds.unsqueeze(2)   # [B, q, m', 3]
            m = kernel.shape[2]
            idx, w = idw_weights(kernel.reshape(b, q * m, 3), centred, self.preset.idw_t)
            at_kernel = interpolate_features(scene_feats, idx, w).reshape(b, q, m, -1)
            obj_feats = object_feats if object_index is None else object_feats[object_index]
            parts.append(self.kernel_conv(at_kernel, obj_feats))               # F_SO|p
        if self.seed_branch is not None:
            parts.append(self.seed_branch(seeds))
        return self.critic(torch.cat(parts, dim=-1))

    def forward(self, scene_xyz: torch.Tensor, scene_normals: torch.Tensor | None, object_xyz: torch.Tensor,
                query_idx: torch.Tensor, object_index: torch.Tensor | None = None) -> torch.Tensor:
        """Logits [B, q] (pre-sigmoid) of the object succeeding at scene points ``query_idx``.

        scene_xyz [B, n, 3], scene_normals [B, n, 3] (or None unless b-posnor),
        object_xyz [B, m, 3], query_idx [B, q] long; all cambase.

        Grouped form (training on several trials of one scene): ``object_xyz`` [U, m, 3]
        holds the U distinct acting objects of the batch and ``object_index`` [B, q] names
        the object of every query.  Each scene is encoded once, each object once, and the
        per-query parts (Conv_object at the query point, critic) run batched over all
        queries; in eval mode the logits equal those of one sample at a time.
        """
        scene_xyz = check_cloud("scene_xyz", scene_xyz)
        object_xyz = check_cloud("object_xyz", object_xyz,
                                 batch=scene_xyz.shape[0] if object_index is None else None)
        query_idx = check_query(query_idx, *scene_xyz.shape[:2])
        if object_index is not None:
            object_index = check_object_index(object_index, *query_idx.shape, object_xyz.shape[0])
        feats = self.encode_scene(scene_xyz, scene_normals)
        obj_feats, obj_global = self.encode_object(object_xyz)
        return self.score(scene_xyz, feats, object_xyz, obj_feats, obj_global, query_idx, object_index)

    @torch.no_grad()
    def heatmap(self, scene_xyz: torch.Tensor, scene_normals: torch.Tensor | None, object_xyz: torch.Tensor,
                num_seeds: int | None = None, seed_chunk: int = 128):
        """Whole-scene affordance, the paper's inference (straightforward, not the fast path).

        FPS picks k = ``num_seeds`` (default: the preset's) seeds, they are scored in chunks
        of ``seed_chunk`` (exact in eval mode), and the seed logits are interpolated back to
        all n points by eq. 1 before the sigmoid (as the reference code).  Task masks are
        the caller's job.

        Returns (probabilities [B, n] in [0, 1], seed_idx [B, k] long, seed_logits [B, k]).
        """
        scene_xyz = check_cloud("scene_xyz", scene_xyz)
        object_xyz = check_cloud("object_xyz", object_xyz, batch=scene_xyz.shape[0])
        k = int(num_seeds or self.preset.n_seeds)
        if k < 1 or seed_chunk < 1:
            raise ValueError("num_seeds and seed_chunk must be >= 1")
        feats = self.encode_scene(scene_xyz, scene_normals)
        obj_feats, obj_global = self.encode_object(object_xyz)
        seed_idx = farthest_point_sample(scene_xyz, min(k, scene_xyz.shape[1]))
        logits = torch.cat([self.score(scene_xyz, feats, object_xyz, obj_feats, obj_global, seed_idx[:, s:s + seed_chunk])
                            for s in range(0, seed_idx.shape[1], seed_chunk)], dim=1)
        seeds = gather_points(scene_xyz, seed_idx)
        idx, w = idw_weights(scene_xyz, seeds, self.preset.idw_t)
        full = interpolate_features(logits.unsqueeze(-1), idx, w).squeeze(-1)
        return torch.sigmoid(full), seed_idx, logits
