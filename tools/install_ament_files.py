"""Install setup.py's ``data_files`` (the ament index entries) into a venv, develop-style.

``pip install -e .`` installs the Python packages but never the ``data_files`` of setup.py,
which is what ``ros2 run o2o_afford_ros affordance_node`` needs:

    <prefix>/share/ament_index/resource_index/packages/o2o_afford_ros   (index marker)
    <prefix>/share/o2o_afford_ros/package.xml
    <prefix>/share/o2o_afford_ros/config/*.yaml|*.xml
    <prefix>/share/o2o_afford_ros/launch/affordance.launch.py              (ros2 launch)
    <prefix>/share/o2o_afford_ros/rviz/affordance.rviz
    <prefix>/lib/o2o_afford_ros/affordance_node                           (the executables)
    <prefix>/lib/o2o_afford_ros/affordance_lifecycle_node

This script reads the list from setup.py itself (``run_setup(stop_after='init')``, so
setup.py stays the single source) and installs it under ``sys.prefix`` the way
``colcon build --symlink-install`` does: plain files become symlinks to the working tree
(edits show up without reinstalling), Python scripts become executable copies whose
``#!`` line names this interpreter (``/usr/bin/env python3`` would find a python without
rclpy when the venv is not activated).  Files it installed before and that setup.py no
longer lists are removed (the list lives in ``<prefix>/.o2o_ament_files.txt``).

It also installs ``o2o_ament_prefix.pth`` into site-packages, which appends ``sys.prefix``
to ``AMENT_PREFIX_PATH`` at interpreter start-up, so ament_index_python (and thus
``get_package_share_directory``) finds the venv's packages without sourcing a setup file.

Usage (from the repository root):  .venv/bin/python tools/install_ament_files.py
"""

from __future__ import annotations

import os
import stat
import sys
import sysconfig
from pathlib import Path

MANIFEST_NAME = ".o2o_ament_files.txt"
PTH_NAME = "o2o_ament_prefix.pth"
HOOK_MODULE = "o2o_ament_prefix"

HOOK_SOURCE = '''"""Installed by o2o-afford-ros tools/install_ament_files.py (loaded by o2o_ament_prefix.pth).

Appends this interpreter's prefix (a venv holding the ROS 2 wheels and the o2o packages)
to AMENT_PREFIX_PATH, as sourcing a ROS workspace's setup file would, so that
ament_index_python resolves o2o_afford_ros and o2o_afford_msgs without sourcing anything.
Prefixes already listed (a sourced ROS install, an overlay) keep their priority.
"""
import os as _os
import sys as _sys


def _add_prefix() -> None:
    parts = [p for p in _os.environ.get("AMENT_PREFIX_PATH", "").split(_os.pathsep) if p]
    if _sys.prefix not in parts:
        _os.environ["AMENT_PREFIX_PATH"] = _os.pathsep.join(parts + [_sys.prefix])


_add_prefix()
'''


def read_data_files(setup_py: Path) -> list[tuple[str, list[str]]]:
    """setup.py's ``data_files`` as [(destination dir relative to the prefix, [source paths])]."""
    from distutils.core import run_setup

    import setuptools  # noqa: F401  (routes distutils to setuptools' copy)

    cwd = os.getcwd()
    os.chdir(setup_py.parent)  # setup.py's globs are relative to its folder
    try:
        dist = run_setup(str(setup_py), stop_after="init")
    finally:
        os.chdir(cwd)
    entries = []
    for item in dist.data_files or []:
        if isinstance(item, str):  # a bare file name installs into the prefix itself
            entries.append((".", [item]))
        else:
            dest, files = item
            entries.append((dest, list(files)))
    return entries


def is_python_script(path: Path) -> bool:
    """Executable file whose first line is a ``#!`` naming python."""
    if not (path.is_file() and os.access(path, os.X_OK)):
        return False
    with path.open("rb") as handle:
        first = handle.readline()
    return first.startswith(b"#!") and b"python" in first


def install_script(source: Path, target: Path, interpreter: str) -> None:
    """Copy a Python script with its ``#!`` line replaced by ``interpreter``; mode 0755."""
    lines = source.read_text().splitlines(keepends=True)
    text = f"#!{interpreter}\n" + "".join(lines[1:])
    if target.is_symlink() or (target.exists() and target.read_text() != text):
        target.unlink()
    if not target.exists():
        target.write_text(text)
    target.chmod(target.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH
                 | stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)


def install_symlink(source: Path, target: Path) -> None:
    """Make ``target`` a symlink to ``source`` (replacing whatever is there)."""
    if target.is_symlink() and os.readlink(target) == str(source):
        return
    if target.exists() or target.is_symlink():
        if target.is_dir() and not target.is_symlink():
            raise ValueError(f"{target} is a directory; cannot install {source} there")
        target.unlink()
    target.symlink_to(source)


def install_data_files(root: Path, prefix: Path, interpreter: str) -> list[Path]:
    """Install every data file of ``root``/setup.py under ``prefix``; returns the targets."""
    installed = []
    for dest, files in read_data_files(root / "setup.py"):
        dest_dir = prefix / dest
        dest_dir.mkdir(parents=True, exist_ok=True)
        for name in files:
            source = (root / name).resolve()
            if not source.is_file():
                raise FileNotFoundError(f"setup.py lists {name}, which does not exist")
            target = dest_dir / source.name
            if is_python_script(source):
                install_script(source, target, interpreter)
            else:
                install_symlink(source, target)
            installed.append(target)
    return installed


def remove_stale(prefix: Path, installed: list[Path]) -> list[Path]:
    """Delete files a previous run installed that are no longer listed; update the manifest."""
    manifest = prefix / MANIFEST_NAME
    previous = manifest.read_text().split("\n") if manifest.exists() else []
    current = {str(p) for p in installed}
    removed = []
    for line in previous:
        path = Path(line)
        if line and line not in current and (path.is_symlink() or path.is_file()):
            path.unlink()
            removed.append(path)
    manifest.write_text("\n".join(sorted(current)) + "\n")
    return removed


def install_prefix_hook(site_packages: Path) -> Path:
    """Write the AMENT_PREFIX_PATH start-up hook (module + .pth) into ``site_packages``."""
    (site_packages / f"{HOOK_MODULE}.py").write_text(HOOK_SOURCE)
    pth = site_packages / PTH_NAME
    pth.write_text(f"import {HOOK_MODULE}\n")
    return pth


def main() -> int:
    root = Path(__file__).resolve().parent.parent
    prefix = Path(sys.prefix)
    if prefix == Path(sys.base_prefix):
        print("install_ament_files.py: run it with the venv's python, not the system one",
              file=sys.stderr)
        return 2
    installed = install_data_files(root, prefix, sys.executable)
    for path in remove_stale(prefix, installed):
        print(f"  removed stale {path.relative_to(prefix)}")
    for path in installed:
        kind = "symlink" if path.is_symlink() else "script "
        print(f"  {kind} {path.relative_to(prefix)}")
    hook = install_prefix_hook(Path(sysconfig.get_paths()["purelib"]))
    print(f"  hook    {hook.relative_to(prefix)} (AMENT_PREFIX_PATH += {prefix})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
