"""The fast exact object-kernel convolution (Conv_object) for inference.

Conv_object at seed p is ``max_j MLP([F_S(o_j + p), F_O(o_j)])`` over the m kernel points
(o2o_core.models.heads.ObjectKernelConv), where F_S(x) is the eq.-1 interpolation of the
scene features.  Done straightforwardly (the reference), every one of the k·m kernel
points gathers a 2f-wide concatenation and runs the full first layer.  Here, exactly:

1. BatchNorm is folded into each Linear (eval mode; folding.py).
2. The first layer ``W1 [F_S; F_O] + b1`` is split by input block.  ``W1s F_S`` is
   linear in F_S and eq. 1 is a weighted sum, so ``W1s F_S(x) = sum_l w_l (W1s F_S)(e_l)``:
   the scene half is computed once on the n scene points and then interpolated (a
   weighted ``embedding_bag``, no [k·m, 2f] tensor); the object half ``W1o F_O + b1`` is
   computed once on the m object points and shared by all k seeds.
3. Layers 2..L are GEMMs over chunks of seeds (bounded memory, cache-sized blocks); the
   last layer's bias and ReLU are applied after the max-pool, which is exact because
   ``x -> relu(x + b)`` is monotonic (also in float rounding).
4. ``compute_dtype=torch.bfloat16`` runs layers 2..L in bf16 (AMX on this CPU; tensor
   cores on CUDA); the first layer and the pooling result stay float32.
5. With the native kernels (``native_lib``, CPU only; o2o_core/native/kernel_mlp.c) the
   memory-bound steps are fused: the interpolated first layer with its bias and ReLU is
   one pass that writes the layer-2 input directly (float32 or bf16), and the max-pool
   over the m kernel points is one pass.  The GEMMs stay torch's (oneDNN / AMX).

Shapes: scene points n, kernel points m (m' = 26 for b-bbox), seeds k, yaws Y,
hidden width H (128).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from o2o_core.inference.folding import fold_shared_mlp
from o2o_core.inference.parallel import run_tasks

#: Seeds per GEMM block: 16 seeds x 1000 points x 128 channels = 8 MB of float32.
DEFAULT_SEED_CHUNK = 16


def block_queries(kernel_base_y: torch.Tensor, seeds: torch.Tensor) -> torch.Tensor:
    """Kernel points of one block: base [m, 3] + seeds [c, 3] -> [c*m, 3], row ``i*m + j``."""
    return (kernel_base_y.unsqueeze(0) + seeds.unsqueeze(1)).reshape(-1, 3)


class FastKernelScorer:
    """Folded, split weights of one model's Conv_object; see the module docstring.

    Args:
        kernel_conv: the model's ``ObjectKernelConv`` (its MLP must be Linear/BN/ReLU blocks).
        compute_dtype: dtype of layers 2..L (float32 or bfloat16).
        seed_chunk: seeds per block.
        native_lib: the compiled kernels (``o2o_core.native.load()``) for the fused CPU
            steps, or None for plain torch ops (any device).
    """

    def __init__(self, kernel_conv, compute_dtype: torch.dtype = torch.float32,
                 seed_chunk: int = DEFAULT_SEED_CHUNK, native_lib=None):
        if compute_dtype not in (torch.float32, torch.bfloat16):
            raise ValueError(f"compute_dtype must be float32 or bfloat16, got {compute_dtype}")
        if int(seed_chunk) < 1:
            raise ValueError(f"seed_chunk must be >= 1, got {seed_chunk}")
        layers = fold_shared_mlp(kernel_conv.mlp)
        fs = int(kernel_conv.scene_dim)
        w1, b1 = layers[0]
        if w1.shape[1] != fs + int(kernel_conv.object_dim):
            raise ValueError("kernel MLP input width does not match scene_dim + object_dim")
        self.w1_scene_t = w1[:, :fs].t().contiguous()          # [f_s, H]
        self.w1_object_t = w1[:, fs:].t().contiguous()         # [f_o, H]
        self.b1 = b1
        self.hidden = [(w.t().contiguous().to(compute_dtype), b) for w, b in layers[1:]]
        self.compute_dtype = compute_dtype
        self.seed_chunk = int(seed_chunk)
        self.out_dim = layers[-1][0].shape[0]
        self.native = native_lib

    def to(self, device) -> FastKernelScorer:
        """Move the weights to ``device`` (returns self; the native kernels are CPU only)."""
        if torch.device(device).type != "cpu":
            self.native = None
        self.w1_scene_t = self.w1_scene_t.to(device)
        self.w1_object_t = self.w1_object_t.to(device)
        self.b1 = self.b1.to(device)
        self.hidden = [(w.to(device), b.to(device)) for w, b in self.hidden]
        return self

    def scene_half(self, scene_feats: torch.Tensor) -> torch.Tensor:
        """``W1s F_S``: scene features [n, f_s] -> [n, H] (no bias).

        float32; bfloat16 when the hidden layers run in bf16 with the native kernels (the
        fused first layer then gathers half the bytes per kernel point).
        """
        half = scene_feats.float() @ self.w1_scene_t
        if self.native is not None and self.compute_dtype == torch.bfloat16 and self.hidden:
            return half.to(torch.bfloat16)
        return half

    def object_half(self, object_feats: torch.Tensor) -> torch.Tensor:
        """``W1o F_O + b1``: object features [Y, m, f_o] -> [Y, m, H] float32."""
        return torch.addmm(self.b1, object_feats.float().reshape(-1, object_feats.shape[-1]),
                           self.w1_object_t).reshape(*object_feats.shape[:-1], -1)

    def _block(self, scene_half, object_half_y, kernel_base_y, seeds, neighbours, y, s):
        """Conv_object of one block of c seeds (``s``: first seed), yaw ``y`` -> [c, H_out] float32."""
        c, m, hid = seeds.shape[0], kernel_base_y.shape[0], scene_half.shape[1]
        idx, w = neighbours(kernel_base_y, seeds, y, slice(s, s + c))     # [c*m, t] each
        if self.native is not None:
            h = self._native_layer1(idx, w, scene_half, object_half_y, c * m)
        else:
            h = F.embedding_bag(idx, scene_half, per_sample_weights=w.to(scene_half.dtype), mode="sum")
            h = h.view(c, m, hid).add_(object_half_y).relu_()
        if not self.hidden:
            return self._max_pool(h, c, m)
        h = h.view(c * m, hid).to(self.compute_dtype)
        for w_l, b_l in self.hidden[:-1]:
            if h.dtype == torch.float32:   # mm + in-place bias is ~2x faster than addmm on CPU fp32
                h = torch.mm(h, w_l).add_(b_l).relu_()
            elif self.native is not None:  # bf16: bias-free GEMM, then one fused pass for bias + ReLU
                h = torch.mm(h, w_l)
                self.native.o2o_bias_relu_bf16(h.data_ptr(), h.shape[0], h.shape[1], b_l.float().contiguous().data_ptr())
            else:                          # bf16: addmm (elementwise bf16 ops are the slow part)
                h = torch.addmm(b_l.to(h.dtype), h, w_l).relu_()
        last_w, last_b = self.hidden[-1]
        pre = self._max_pool(torch.mm(h, last_w), c, m)                  # bias/ReLU after the max
        return (pre + last_b).relu_()

    def _native_layer1(self, idx, w, scene_half, object_half_y, rows):
        """Fused eq.-1 interpolation + object half + ReLU -> [rows, H] in the layer-2 dtype."""
        dtype = self.compute_dtype if self.hidden else torch.float32
        idx, w = idx.contiguous(), w.float().contiguous()
        a, b = scene_half.contiguous(), object_half_y.float().contiguous()
        if a.dtype not in (torch.float32, torch.bfloat16):
            a = a.float()
        out = torch.empty(rows, a.shape[1], dtype=dtype)
        status = self.native.o2o_idw_layer1(idx.data_ptr(), w.data_ptr(), rows, idx.shape[1], a.data_ptr(),
                                            int(a.dtype == torch.bfloat16), b.data_ptr(), b.shape[0],
                                            a.shape[1], out.data_ptr(), int(dtype == torch.bfloat16))
        if status != 0:
            raise RuntimeError(f"o2o_idw_layer1 failed with status {status}")
        return out

    def _max_pool(self, x, c, m):
        """Max over the m kernel points: x [c*m, H] (or [c, m, H]) -> [c, H] float32."""
        if self.native is None or x.dtype not in (torch.float32, torch.bfloat16):
            return x.view(c, m, -1).amax(dim=1).float()
        x = x.contiguous()
        out = torch.empty(c, x.shape[-1], dtype=torch.float32)
        fn = self.native.o2o_max_pool_bf16 if x.dtype == torch.bfloat16 else self.native.o2o_max_pool_f32
        fn(x.data_ptr(), c, m, x.shape[-1], out.data_ptr())
        return out

    def pooled(self, scene_half: torch.Tensor, object_half: torch.Tensor, kernel_base: torch.Tensor,
               seeds: torch.Tensor, neighbours, workers: int = 1) -> torch.Tensor:
        """Conv_object output for every (yaw, seed).

        Args:
            scene_half: [n, H] from :meth:`scene_half`.
            object_half: [Y, m, H] from :meth:`object_half`.
            kernel_base: [Y, m, 3] kernel points of each yaw relative to the seed (centred frame).
            seeds: [k, 3] seed positions (centred frame).
            neighbours: callable (kernel base [m, 3] of yaw y, seeds [c, 3] of the block, y,
                seed slice) -> (idx [c*m, t] into the n scene points, normalised eq.-1
                weights [c*m, t]) of the queries ``base[j] + seeds[i]`` (row ``i*m + j``;
                :func:`block_queries`); called once per block.
            workers: blocks run concurrently on this many threads, each with single-threaded
                torch ops (coarse-grained parallelism: no per-op thread barrier, which
                matters on a small, shared CPU).  1 = sequential with torch's own threads.

        Returns:
            [Y, k, H_out] float32.
        """
        y_count, k = kernel_base.shape[0], seeds.shape[0]
        out = torch.empty(y_count, k, self.out_dim, dtype=torch.float32, device=scene_half.device)
        blocks = [(y, s) for y in range(y_count) for s in range(0, k, self.seed_chunk)]

        def task(y, s):
            def run():
                out[y, s:s + self.seed_chunk] = self._block(scene_half, object_half[y], kernel_base[y],
                                                            seeds[s:s + self.seed_chunk], neighbours, y, s)
            return run

        run_tasks([task(y, s) for y, s in blocks], workers)
        return out
