"""tools/install_ament_files.py: setup.py's data_files installed develop-style into a prefix."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _load_tool():
    spec = importlib.util.spec_from_file_location(
        "install_ament_files", ROOT / "tools" / "install_ament_files.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


tool = _load_tool()


def test_reads_the_ament_entries_from_setup_py():
    entries = dict(tool.read_data_files(ROOT / "setup.py"))
    assert entries["share/ament_index/resource_index/packages"] == ["resource/o2o_afford_ros"]
    assert entries["share/o2o_afford_ros"] == ["package.xml"]
    assert "config/affordance_node.yaml" in entries["share/o2o_afford_ros/config"]
    assert entries["lib/o2o_afford_ros"] == ["scripts/affordance_node", "scripts/affordance_lifecycle_node"]


def test_installs_symlinks_and_an_executable_with_the_given_interpreter(tmp_path):
    installed = tool.install_data_files(ROOT, tmp_path, "/opt/venv/bin/python")
    for name in ("affordance_node", "affordance_lifecycle_node"):
        exe = tmp_path / "lib" / "o2o_afford_ros" / name
        assert exe in installed and not exe.is_symlink() and os.access(exe, os.X_OK)
        source_lines = (ROOT / "scripts" / name).read_text().splitlines()
        assert exe.read_text().splitlines() == ["#!/opt/venv/bin/python", *source_lines[1:]]
    xml = tmp_path / "share" / "o2o_afford_ros" / "package.xml"
    assert xml.is_symlink() and xml.resolve() == (ROOT / "package.xml").resolve()
    marker = tmp_path / "share" / "ament_index" / "resource_index" / "packages" / "o2o_afford_ros"
    assert marker.is_symlink()
    # A second run changes nothing and reports the same files.
    assert tool.install_data_files(ROOT, tmp_path, "/opt/venv/bin/python") == installed


def test_removes_files_it_installed_before_that_are_no_longer_listed(tmp_path):
    stale = tmp_path / "share" / "o2o_afford_ros" / "config" / "old.yaml"
    stale.parent.mkdir(parents=True)
    stale.write_text("x: 1\n")
    keep = tmp_path / "share" / "someone_else.txt"
    keep.write_text("not ours\n")
    (tmp_path / tool.MANIFEST_NAME).write_text(f"{stale}\n")
    installed = tool.install_data_files(ROOT, tmp_path, sys.executable)
    assert tool.remove_stale(tmp_path, installed) == [stale]
    assert not stale.exists() and keep.exists()
    listed = (tmp_path / tool.MANIFEST_NAME).read_text().split()
    assert sorted(listed) == sorted(str(p) for p in installed)


def test_prefix_hook_appends_sys_prefix_once_and_keeps_existing_order(tmp_path):
    tool.install_prefix_hook(tmp_path)
    # -S: no site-packages .pth files, so only the hook written to tmp_path runs (and
    # sys.prefix is then the base interpreter's: the child prints it first).
    code = ("import os, sys; sys.path.insert(0, sys.argv[1]); import o2o_ament_prefix; "
            "print(sys.prefix); print(os.environ['AMENT_PREFIX_PATH'])")

    def run(value):
        env = {k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"}
        if value is not None:
            env["AMENT_PREFIX_PATH"] = value
        out = subprocess.run([sys.executable, "-S", "-c", code, str(tmp_path)], env=env,
                             capture_output=True, text=True, check=True).stdout
        prefix, value = out.strip().split("\n")
        return prefix, value.split(os.pathsep)

    prefix, _ = run(None)
    assert run(None) == (prefix, [prefix])
    assert run("/opt/ros/jazzy") == (prefix, ["/opt/ros/jazzy", prefix])
    assert run(f"/ws/install{os.pathsep}{prefix}") == (prefix, ["/ws/install", prefix])
    assert (tmp_path / tool.PTH_NAME).read_text() == f"import {tool.HOOK_MODULE}\n"
