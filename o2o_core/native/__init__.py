"""Small C kernels of the fast inference path, compiled on first use and loaded with ctypes.

Three sources, one library: ``kernel_knn.c`` (exact t-NN of object-kernel points),
``kernel_mlp.c`` (the fused first layer and max-pool of the object-kernel MLP) and
``kernel_fps.c`` (farthest point sampling, the ``"native"`` backend of
:func:`o2o_core.ops.farthest_point_sample`); see their headers.  :func:`load` compiles them with the system C compiler (``$CC`` or ``cc``) into a
per-user cache and returns the ``ctypes.CDLL``; the build takes about a second and happens
once per source version, compiler and CPU.  ``tools/setup.sh`` runs it so the first
prediction does not pay for it.

Why C and not torch: the search is branchy and per point, and the fused steps are
memory-bound chains of small torch ops; in C they run with the GIL released (ctypes drops
it during the call), so the inference worker threads run them in parallel.

Where no compiler works, or ``O2O_NATIVE=0`` is set, :func:`load` returns None (with one
warning naming the reason) and the callers use the k-d tree path instead (both give the
same neighbours), and FPS uses open3d or torch.

Cache: ``$O2O_NATIVE_CACHE`` or ``$XDG_CACHE_HOME/o2o-afford/native`` (default
``~/.cache/o2o-afford/native``).  The file name holds a digest of the source, the flags,
the compiler's version and this CPU's feature flags (``-march=native`` code must not run
on another CPU).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

SOURCES = [Path(__file__).with_name(name) for name in ("kernel_knn.c", "kernel_mlp.c", "kernel_fps.c")]
FLAGS = ["-O3", "-march=native", "-ffp-contract=off", "-fno-fast-math", "-std=c11", "-fPIC", "-shared"]

_lock = threading.Lock()
_loaded: dict[str, object] = {}


class NativeBuildError(RuntimeError):
    """The C kernels could not be compiled or loaded (the message holds the compiler output)."""


def cache_dir() -> Path:
    """Directory of the compiled libraries (see the module docstring)."""
    if os.environ.get("O2O_NATIVE_CACHE"):
        return Path(os.environ["O2O_NATIVE_CACHE"])
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return root / "o2o-afford" / "native"


def _cpu_flags() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                return line
    except OSError:
        pass
    import platform

    return platform.machine() + platform.processor()


def _compiler() -> str:
    return os.environ.get("CC", "cc")


def _library_path() -> Path:
    cc = _compiler()
    try:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as err:
        raise NativeBuildError(f"no working C compiler ({cc!r}: {err})") from err
    key = hashlib.sha256("\0".join([*(src.read_text() for src in SOURCES), " ".join(FLAGS), cc, version,
                                    _cpu_flags()]).encode()).hexdigest()[:16]
    return cache_dir() / f"libo2o_kernels-{key}.so"


def build() -> Path:
    """Compile the sources into the cache unless the library is there; returns its path."""
    path = _library_path()
    if path.is_file():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=path.parent)
    os.close(fd)
    try:
        proc = subprocess.run([_compiler(), *FLAGS, "-o", tmp, *map(str, SOURCES), "-lm"],
                              capture_output=True, text=True, timeout=300)
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling {', '.join(src.name for src in SOURCES)} failed:\n"
                                   f"{proc.stderr.strip()}")
        os.replace(tmp, path)         # atomic: concurrent builders never see half a file
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _bind(lib: ctypes.CDLL) -> ctypes.CDLL:
    p = ctypes.c_void_p
    i64 = ctypes.c_int64
    lib.o2o_kernel_knn.argtypes = [p, p, p, p, p, i64, p, i64, p, i64, p, i64, ctypes.c_int, p, p, ctypes.c_int, p]
    lib.o2o_kernel_knn.restype = ctypes.c_int
    lib.o2o_kernel_knn_vector_lanes.argtypes = []
    lib.o2o_kernel_knn_vector_lanes.restype = ctypes.c_int
    lib.o2o_idw_layer1.argtypes = [p, p, i64, ctypes.c_int, p, ctypes.c_int, p, i64, i64, p, ctypes.c_int]
    lib.o2o_idw_layer1.restype = ctypes.c_int
    lib.o2o_bias_relu_bf16.argtypes = [p, i64, i64, p]
    lib.o2o_bias_relu_bf16.restype = None
    for name in ("o2o_max_pool_bf16", "o2o_max_pool_f32"):
        getattr(lib, name).argtypes = [p, i64, i64, i64, p]
        getattr(lib, name).restype = None
    lib.o2o_fps.argtypes = [p, i64, i64, i64, p, p, ctypes.c_int]
    lib.o2o_fps.restype = ctypes.c_int
    return lib


def load(required: bool = False):
    """The compiled kernels as a ``ctypes.CDLL``, or None when unavailable (see module docstring).

    ``required=True`` raises :class:`NativeBuildError` instead of returning None.
    """
    with _lock:
        if "lib" not in _loaded:
            _loaded["lib"], _loaded["why"] = _try_load()
            if _loaded["lib"] is None and not required:
                warnings.warn(f"o2o_core.native unavailable ({_loaded['why']}); the fast path falls back to "
                              f"the k-d tree 3-NN (same neighbours, slower) and FPS to open3d or torch", RuntimeWarning, stacklevel=2)
        if _loaded["lib"] is None and required:
            raise NativeBuildError(str(_loaded.get("why") or "the native kernels are unavailable"))
        return _loaded["lib"]


def _try_load():
    """(library, None) or (None, reason)."""
    if os.environ.get("O2O_NATIVE", "1") == "0":
        return None, "the native kernels are disabled by O2O_NATIVE=0"
    try:
        return _bind(ctypes.CDLL(str(build()))), None
    except (NativeBuildError, OSError) as err:
        return None, str(err)
