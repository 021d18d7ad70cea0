"""Which source produced a record: the git commit of the checked-out code, when there is one,
and the paths a record names, written so that they hold on another machine.

Data manifests and training checkpoints store :func:`source_revision` so that a result
can be traced to the code that made it (an installed copy without git reports None).
Shipped weights and committed evaluation reports name their runs and splits through
:func:`portable_path`.
"""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[2]   # the checkout that holds o2o_core/


@functools.lru_cache(maxsize=1)
def source_revision() -> dict:
    """``{"commit": sha or None, "dirty": bool or None}`` of the tree holding this package.

    ``dirty`` is True when tracked files differ from the commit (untracked files are not
    counted).  Both are None outside a git checkout or without a git executable.
    """
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(_ROOT), *args], capture_output=True, text=True,
                                 timeout=10, check=True)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip()

    commit = git("rev-parse", "--verify", "HEAD")
    if not commit:
        return {"commit": None, "dirty": None}
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": None if status is None else bool(status)}


def portable_path(path: str | Path, root: str | Path | None = None) -> str:
    """``path`` relative to ``root`` (default: the working directory) where it lies below it,
    else ``path`` as given; POSIX form.

    A committed record that names ``/home/me/o2o/runs/...`` names one machine's checkout;
    ``runs/...`` names the run wherever the repository is cloned.
    """
    root = Path(root if root is not None else Path.cwd()).resolve()
    try:
        return Path(path).resolve().relative_to(root).as_posix()
    except ValueError:
        return Path(path).as_posix()
