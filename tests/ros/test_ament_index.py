"""The ament index: `ros2 run o2o_afford_ros affordance_node` resolves and runs from the venv.

ros2cli is not on PyPI, so resolve_like_ros2_run() repeats what Jazzy's ros2run does
(ros2pkg.api.get_executable_paths + ros2run.api.get_executable_path): the package prefix
from ament_index_python, every executable file under <prefix>/lib/<package>, the one whose
name matches; ros2run then executes that path directly (its #! line picks the python).
The executable runs here with a bare PATH (no venv activated), as from a plain shell.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.ros

PACKAGE, EXECUTABLE = "o2o_afford_ros", "affordance_node"
ROOT = Path(__file__).resolve().parents[2]


def resolve_like_ros2_run(package: str, executable: str, prefix: str | None = None) -> str:
    """Path `ros2 run package executable` would execute (Jazzy ros2run semantics).

    ``prefix``: the package's prefix as the ament index gives it (default: this process's
    index, ``get_package_prefix(package)``).
    """
    from ament_index_python.packages import get_package_prefix

    base = os.path.join(prefix or get_package_prefix(package), "lib", package)
    matches = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in sorted(filenames):
            path = os.path.join(dirpath, name)
            if os.access(path, os.X_OK) and name == executable:
                matches.append(path)
    assert len(matches) == 1, f"ros2 run would find {matches or 'no'} {executable} in {base}"
    return matches[0]


def run_node(*args: str) -> subprocess.CompletedProcess:
    """Execute the resolved executable as ros2run does, with a shell's bare environment."""
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp"),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return subprocess.run([resolve_like_ros2_run(PACKAGE, EXECUTABLE), *args], env=env,
                          capture_output=True, text=True, timeout=60)


def resolved_parameters(*ros_args: str) -> dict:
    result = run_node("--print-parameters", "--ros-args", *ros_args)
    assert result.returncode == 0, result.stderr
    return yaml.safe_load(result.stdout)["affordance_node"]["ros__parameters"]


def test_package_is_in_the_venv_ament_index():
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    assert Path(get_package_prefix(PACKAGE)).resolve() == Path(sys.prefix).resolve()
    share = Path(get_package_share_directory(PACKAGE))
    assert (share / "package.xml").read_text() == (ROOT / "package.xml").read_text()
    for name in ("affordance_node.yaml", "fastdds_profile.xml"):
        assert (share / "config" / name).read_text() == (ROOT / "config" / name).read_text()
    assert Path(get_package_share_directory("o2o_afford_msgs"), "package.xml").is_file()


def test_executable_resolves_like_ros2_run():
    path = Path(resolve_like_ros2_run(PACKAGE, EXECUTABLE))
    assert path == Path(sys.prefix, "lib", PACKAGE, EXECUTABLE)
    shebang = path.read_text().splitlines()[0]
    assert shebang == f"#!{sys.executable}", "the #! line must name the venv's python"


def test_help_runs_and_lists_parameters():
    result = run_node("--help")
    assert result.returncode == 0, result.stderr
    assert "usage: affordance_node" in result.stdout
    for name in ("task", "top_k", "device", "scene_reliability"):
        assert f"  {name} = " in result.stdout


def test_ros_args_overrides_reach_the_resolved_parameters():
    defaults = resolved_parameters()
    values = resolved_parameters("-p", "task:=pushing", "-p", "top_k:=3",
                                 "-p", "publish_markers:=false")
    assert (values["task"], values["top_k"], values["publish_markers"]) == ("pushing", 3, False)
    assert defaults["task"] == "placement" and defaults["top_k"] != 3
    unchanged = {k: v for k, v in values.items() if k not in ("task", "top_k", "publish_markers")}
    assert unchanged == {k: defaults[k] for k in unchanged}


def test_installed_params_file_and_a_later_override_apply():
    from ament_index_python.packages import get_package_share_directory

    params_file = Path(get_package_share_directory(PACKAGE), "config", "affordance_node.yaml")
    shipped = yaml.safe_load(params_file.read_text())["/**"]["ros__parameters"]
    values = resolved_parameters("--params-file", str(params_file), "-p", "task:=stacking")
    assert values == {**shipped, "task": "stacking"}


def test_invalid_override_fails_with_a_reason():
    result = run_node("--print-parameters", "--ros-args", "-p", "task:=juggling")
    assert result.returncode != 0
    assert "task" in result.stderr and "juggling" in result.stderr
