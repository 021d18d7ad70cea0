"""The colcon route: both packages build in a workspace of their own and run from it.

The workspace is the one named by ``O2O_COLCON_WS`` (.ci/run builds it with
tools/colcon_build.sh before the suite), else one this module builds in a temporary
folder (about a minute on 2 cores).  Either way a failed build fails these tests.
Everything then runs in the environment that ``. install/setup.sh`` gives (the venv's
``bin`` first on PATH, as for the venv that ran colcon), and checks that the install
space, not the venv's editable install, is what ``ros2 run`` and Python find.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("o2o_afford_msgs", "o2o_afford_ros")
EXECUTABLES = ("affordance_node", "affordance_lifecycle_node")


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    given = os.environ.get("O2O_COLCON_WS")
    if given:
        ws = Path(given)
        assert (ws / "install" / "setup.sh").is_file(), f"O2O_COLCON_WS={ws} holds no build"
        return ws
    ws = tmp_path_factory.mktemp("colcon_ws")
    result = subprocess.run(["bash", str(ROOT / "tools" / "colcon_build.sh"), str(ws)],
                            capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return ws


@pytest.fixture(scope="module")
def install_env(workspace) -> dict:
    """The environment after ``. install/setup.sh`` in a shell with the venv's bin on PATH."""
    base = {"PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin",
            "HOME": os.environ.get("HOME", "/tmp"), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    out = subprocess.run(["bash", "-c", f'. "{workspace}/install/setup.sh" && env -0'],
                         env=base, capture_output=True, check=True, timeout=60).stdout
    return dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)


def run_python(env: dict, code: str) -> str:
    """``python -c code`` in ``env``, outside the checkout (whose packages would come first)."""
    result = subprocess.run(["python", "-c", code], env=env, capture_output=True, text=True,
                            timeout=120, cwd="/")
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_both_packages_are_in_the_install_space(workspace):
    for package in PACKAGES:
        marker = workspace / "install" / package / "share" / "ament_index" / "resource_index"
        assert (marker / "packages" / package).is_file(), f"{package} was not built"
    share = workspace / "install" / "o2o_afford_ros" / "share" / "o2o_afford_ros"
    for name in ("package.xml", "config/affordance_node.yaml", "launch/affordance.launch.py",
                 "rviz/affordance.rviz"):
        assert (share / name).read_text() == (ROOT / name).read_text(), name


def test_ament_index_resolves_the_install_space_first(workspace, install_env):
    prefixes = run_python(install_env, (
        "from ament_index_python.packages import get_package_prefix\n"
        f"for p in {PACKAGES!r}: print(get_package_prefix(p))")).split()
    assert prefixes == [str(workspace / "install" / p) for p in PACKAGES]


@pytest.mark.parametrize("executable", EXECUTABLES)
def test_ros2_run_resolution_finds_and_runs_the_built_executable(workspace, install_env,
                                                                 executable):
    from test_ament_index import resolve_like_ros2_run

    prefix = workspace / "install" / "o2o_afford_ros"
    path = resolve_like_ros2_run("o2o_afford_ros", executable, prefix=str(prefix))
    assert path == str(prefix / "lib" / "o2o_afford_ros" / executable)
    result = subprocess.run([path, "--help"], env=install_env, capture_output=True, text=True,
                            timeout=120, cwd="/")
    assert result.returncode == 0, result.stderr
    assert f"usage: {executable}" in result.stdout and "  task = " in result.stdout


def test_python_imports_come_from_the_install_space(workspace, install_env):
    out = run_python(install_env, (
        "import o2o_afford_ros, o2o_core, o2o_afford_msgs\n"
        "from rclpy.serialization import deserialize_message, serialize_message\n"
        "from o2o_afford_msgs.msg import AffordanceResult\n"
        "msg = AffordanceResult(task='fitting', model_id='m')\n"
        "assert deserialize_message(serialize_message(msg), AffordanceResult) == msg\n"
        "for m in (o2o_afford_ros, o2o_core, o2o_afford_msgs): print(m.__file__)\n"))
    ros, core, msgs = out.split()
    install = workspace / "install"
    assert Path(ros).is_relative_to(install / "o2o_afford_ros")
    assert Path(core).is_relative_to(install / "o2o_afford_ros")
    assert Path(msgs).is_relative_to(install / "o2o_afford_msgs")
