"""Use the project-local software Vulkan driver (Mesa lavapipe, ``make setup-vulkan``).

``tools/setup_vulkan.sh`` unpacks lavapipe into ``<repo>/.vulkan`` on a machine where SAPIEN
finds no Vulkan device, and writes ``env.sh`` (which tools/hermetic.sh sources, so tests
and ``make`` targets see it) and ``env.json``.  A Python process started without that
environment (``o2o datagen --camera sapien`` from a plain shell) calls
:func:`activate_project_vulkan` before SAPIEN creates its render system: it preloads the
newer libdrm that lavapipe needs (``LD_LIBRARY_PATH`` only takes effect at process start,
so the libraries are loaded by path instead) and points ``VK_ICD_FILENAMES`` at the ICD;
child processes inherit both variables.  Nothing happens when ``VK_ICD_FILENAMES`` is
already set or the folder does not exist (a GPU machine, an installed package).
``O2O_VULKAN_DIR`` overrides the folder.
"""

from __future__ import annotations

import ctypes
import functools
import json
import os
from pathlib import Path


def vulkan_dir() -> Path:
    """The folder ``make setup-vulkan`` fills (``O2O_VULKAN_DIR`` or ``<repo>/.vulkan``)."""
    return Path(os.environ.get("O2O_VULKAN_DIR") or Path(__file__).resolve().parents[2] / ".vulkan")


@functools.lru_cache(maxsize=1)
def activate_project_vulkan() -> str | None:
    """Point this process (and its children) at the project's lavapipe -> the ICD path, or None.

    None when ``VK_ICD_FILENAMES`` is set already or there is no project lavapipe.
    Raises RuntimeError naming the file when the folder is incomplete (rerun
    ``make setup-vulkan``).
    """
    env_file = vulkan_dir() / "env.json"
    if os.environ.get("VK_ICD_FILENAMES") or not env_file.is_file():
        return None
    cfg = json.loads(env_file.read_text())
    for path in [cfg["VK_ICD_FILENAMES"], *cfg["preload"]]:
        if not Path(path).is_file():
            raise RuntimeError(f"{path} is missing: rerun `make setup-vulkan`")
    for lib in cfg["preload"]:  # before the ICD loads them by soname
        ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
    os.environ["VK_ICD_FILENAMES"] = cfg["VK_ICD_FILENAMES"]
    old = os.environ.get("LD_LIBRARY_PATH")
    os.environ["LD_LIBRARY_PATH"] = cfg["LD_LIBRARY_PATH"] + (f":{old}" if old else "")
    return cfg["VK_ICD_FILENAMES"]
