"""Multi-process data-parallel training (DDP) started by ``torchrun`` with the same command.

``torchrun --nproc_per_node N -m o2o_core.cli train ...`` sets RANK, WORLD_SIZE,
LOCAL_RANK and MASTER_ADDR/PORT; :func:`init_distributed` reads them.  Backend: NCCL on
CUDA, gloo on CPU.  Each process gets ``batch_size / world_size`` samples of every global
batch (the sampler slices it), so hyper-parameters mean the same at any process count.
Without those variables (a plain ``o2o train``) everything here is a no-op.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from o2o_core.platform.devices import resolve_device


@dataclass(frozen=True)
class DistInfo:
    """rank / world size of this process; ``device`` is the torch device it trains on."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed(device_name: str) -> DistInfo:
    """Join the torchrun process group when WORLD_SIZE > 1; pick this process's device."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = resolve_device(device_name, local_rank)
    if world_size > 1:
        import torch.distributed as dist
        if not dist.is_initialized():
            backend = "nccl" if device.type == "cuda" else "gloo"
            if device.type == "cuda":
                torch.cuda.set_device(device)
            dist.init_process_group(backend=backend)
    return DistInfo(rank, world_size, local_rank, device)


def wrap_model(model: torch.nn.Module, info: DistInfo) -> torch.nn.Module:
    """DDP-wrap ``model`` (already on ``info.device``) when distributed; batch-norm statistics
    are synchronised across processes (SyncBatchNorm) so every process normalises alike."""
    if not info.enabled:
        return model
    from torch.nn.parallel import DistributedDataParallel
    if info.device.type == "cuda":
        model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
        return DistributedDataParallel(model, device_ids=[info.device.index])
    return DistributedDataParallel(model)


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """The plain module inside a DDP wrapper (or ``model`` itself)."""
    return model.module if hasattr(model, "module") else model


def barrier(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist
        dist.barrier()


def all_reduce_mean(value: torch.Tensor, info: DistInfo) -> torch.Tensor:
    """Mean of ``value`` over processes (itself when not distributed)."""
    if not info.enabled:
        return value
    import torch.distributed as dist
    value = value.detach().clone()
    dist.all_reduce(value)
    return value / info.world_size


def shutdown(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist
        if dist.is_initialized():
            dist.destroy_process_group()
