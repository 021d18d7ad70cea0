"""The torch device a command, the Predictor or a training process runs on: the one reading
of a ``--device`` value (``o2o train``, ``o2o eval``, ``o2o predict``, the node's ``device``
parameter)."""

from __future__ import annotations

import torch


def resolve_device(device: str | torch.device, local_rank: int = 0) -> torch.device:
    """``auto`` -> CUDA when torch sees a CUDA device, else CPU; ``cpu`` and ``cuda[:i]`` as asked.

    A CUDA device without an index becomes ``cuda:<local_rank mod device count>``: under
    ``torchrun`` each process its own GPU, in a single process ``cuda:0``.  ValueError for
    CUDA where torch sees none, and for any other device type.
    """
    asked = str(device)
    if asked == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    resolved = torch.device(device)
    if resolved.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {asked!r} asked for but torch sees no CUDA device")
        if resolved.index is None:
            resolved = torch.device("cuda", local_rank % torch.cuda.device_count())
    elif resolved.type != "cpu":
        raise ValueError(f"unsupported device {asked!r}; use auto, cpu or cuda[:N]")
    return resolved
