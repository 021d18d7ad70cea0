"""What the CPU can do, detected once: instruction sets and native bf16.

bfloat16 only pays on a CPU that computes it natively (Intel AMX or AVX512-BF16, Arm's
BF16 extension).  Elsewhere PyTorch emulates it: on an AMD EPYC Zen 1 (AVX2 only) bf16
inference measured about 10x slower than fp32.  Every place that offers bf16 (the
Predictor and the node's ``dtype`` parameter, training's ``amp``, the benchmarks) asks
:func:`resolve_cpu_dtype` and falls back to fp32 with one warning where the CPU lacks it.

Usage::

    from o2o_core.platform.cpu_features import cpu_features, resolve_cpu_dtype
    cpu_features().as_dict()      # {'model': 'AMD EPYC ...', 'avx2': True, 'native_bf16': False, ...}
    dtype, warning = resolve_cpu_dtype("bf16")   # ('fp32', 'bf16 requested but ...') on AVX2-only CPUs

Tests simulate other CPUs by passing ``features=`` (a :class:`CpuFeatures` built by hand)
instead of patching the detection.
"""

from __future__ import annotations

import functools
import platform
from dataclasses import dataclass, field

#: /proc/cpuinfo flags that mean native bf16 arithmetic (x86: AMX tiles, AVX512-BF16;
#: aarch64: the BF16 extension, listed as ``bf16`` under "Features").
NATIVE_BF16_FLAGS = frozenset({"amx_bf16", "avx512_bf16", "bf16"})


@dataclass(frozen=True)
class CpuFeatures:
    """The CPU's model name and the instruction-set flags the kernel reports.

    Attributes:
        model: the ``model name`` line of /proc/cpuinfo (``platform.processor()`` elsewhere).
        machine: ``platform.machine()``, e.g. ``x86_64`` or ``aarch64``.
        flags: lower-case feature flags (x86 ``flags`` / Arm ``Features``).
        torch_capability: ``torch.backends.cpu.get_cpu_capability()`` (``AVX512``,
            ``AVX2``, ``DEFAULT``, ...), or ``""`` when torch is not importable.
    """

    model: str
    machine: str
    flags: frozenset = field(default_factory=frozenset)
    torch_capability: str = ""

    @property
    def avx2(self) -> bool:
        return "avx2" in self.flags

    @property
    def avx512f(self) -> bool:
        return "avx512f" in self.flags

    @property
    def amx(self) -> bool:
        return "amx_bf16" in self.flags and "amx_tile" in self.flags

    @property
    def native_bf16(self) -> bool:
        """True where bf16 GEMMs run in hardware (AMX, AVX512-BF16, Arm BF16)."""
        return bool(self.flags & NATIVE_BF16_FLAGS)

    def as_dict(self) -> dict:
        """JSON-able summary for benchmark reports and diagnostics."""
        return {"model": self.model, "machine": self.machine, "avx2": self.avx2,
                "avx512f": self.avx512f, "amx": self.amx, "native_bf16": self.native_bf16,
                "torch_capability": self.torch_capability}


def _read_cpuinfo(path: str = "/proc/cpuinfo") -> tuple[str, frozenset]:
    """(model name, flags) of the first processor in ``path``; ('', {}) where unreadable."""
    model, flags = "", frozenset()
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                key = key.strip().lower()
                if key in ("model name", "hardware", "cpu model") and not model:
                    model = value.strip()
                elif key in ("flags", "features") and not flags:
                    flags = frozenset(value.lower().split())
                if model and flags:
                    break
    except OSError:
        pass
    return model, flags


def _torch_capability() -> str:
    try:
        import torch

        return str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # torch missing or too old: the flags still answer
        return ""


@functools.lru_cache(maxsize=1)
def cpu_features() -> CpuFeatures:
    """The features of the CPU this process runs on (detected once, then cached)."""
    model, flags = _read_cpuinfo()
    return CpuFeatures(model=model or platform.processor() or "unknown",
                       machine=platform.machine(), flags=flags,
                       torch_capability=_torch_capability())


def resolve_cpu_dtype(requested: str, features: CpuFeatures | None = None) -> tuple[str, str | None]:
    """The compute dtype to use on the CPU for ``requested`` (``fp32`` | ``bf16``).

    Returns (dtype, warning): ``('bf16', None)`` where the CPU has native bf16,
    ``('fp32', message)`` where bf16 was asked for but would be emulated, and
    ``(requested, None)`` for anything else.  Raises ValueError for an unknown dtype.
    """
    if requested not in ("fp32", "bf16"):
        raise ValueError(f"unknown dtype {requested!r}; expected 'fp32' or 'bf16'")
    if requested == "fp32":
        return "fp32", None
    features = features if features is not None else cpu_features()
    if features.native_bf16:
        return "bf16", None
    return "fp32", (f"bf16 requested but this CPU ({features.model}) has no native bf16 "
                    "(no AMX / AVX512-BF16); using fp32, since emulated bf16 is several times slower")
