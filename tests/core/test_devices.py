"""resolve_device: the one reading of a --device value (training, o2o eval, the Predictor)."""

import pytest
import torch

from o2o_core.platform.devices import resolve_device


def test_auto_and_cpu_without_cuda(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")
    with pytest.raises(ValueError, match="no CUDA device"):
        resolve_device("cuda")


def test_a_bare_cuda_is_the_local_ranks_gpu(monkeypatch):
    """Under torchrun each process trains on its own GPU; an explicit index is kept."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert resolve_device("auto") == torch.device("cuda", 0)
    assert resolve_device("cuda", local_rank=3) == torch.device("cuda", 1)
    assert resolve_device(torch.device("cuda"), local_rank=1) == torch.device("cuda", 1)
    assert resolve_device("cuda:0", local_rank=1) == torch.device("cuda", 0)


def test_other_device_types_are_refused():
    for name in ("mps", "meta"):
        with pytest.raises(ValueError, match="unsupported device"):
            resolve_device(name)
