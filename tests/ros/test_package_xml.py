"""package.xml declares what the node's code imports, ROS and Python alike, and no more.

Every top-level module imported (anywhere, also inside functions) by o2o_afford_ros/,
o2o_core/ and launch/ is either the standard library, one of this repository's packages,
a ROS 2 package (in the venv's ament index, or one of the ROS packages PyPI lacks), which
must be an ``exec_depend`` of that name, or a Python package with a rosdep key here,
which must be declared under that key.  A new import fails this test until it is
declared (or, with no rosdep key, listed in NO_ROSDEP_KEY and in package.xml's comment).
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ("o2o_afford_ros", "o2o_core", "launch")
OURS = {"o2o_afford_ros", "o2o_core", "sim_datagen"}
#: ROS 2 packages that are not on PyPI, so not in the venv's ament index.
ROS_NOT_ON_PYPI = {"tf2_ros", "launch", "launch_ros", "ros2cli", "rosbag2_py",
                   "message_filters", "sensor_msgs_py"}
#: Python import name -> its rosdep key (rosdistro's rosdep/python.yaml).
ROSDEP_KEYS = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "torch": "python3-torch",
    "yaml": "python3-yaml", "tqdm": "python3-tqdm", "h5py": "python3-h5py",
    "matplotlib": "python3-matplotlib", "open3d": "python3-open3d",
    "trimesh": "python3-trimesh-pip", "rosbags": "python3-rosbags-pip",
}
#: Python imports that have no rosdep key (pip, from requirements.txt).
NO_ROSDEP_KEY = {"safetensors", "pykdtree"}


def imported_modules(sources=SOURCES) -> dict[str, set[str]]:
    """{top-level module: files importing it} over the .py files of ``sources``."""
    found: dict[str, set[str]] = {}
    for source in sources:
        for path in sorted((ROOT / source).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    found.setdefault(name.split(".")[0], set()).add(
                        str(path.relative_to(ROOT)))
    return found


def ament_packages() -> set[str]:
    from ament_index_python.packages import get_packages_with_prefixes

    return set(get_packages_with_prefixes())


def declared(tags=("depend", "exec_depend")) -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {element.text.strip() for tag in tags for element in root.iter(tag)}


def required_dependencies(imports: dict[str, set[str]], ros: set[str]) -> tuple[set, list]:
    """(the package.xml names the imports need, problems: imports nothing classifies)."""
    needed, problems = set(), []
    for name, files in sorted(imports.items()):
        if name in sys.stdlib_module_names or name in OURS or name in NO_ROSDEP_KEY:
            continue
        if name in ros or name in ROS_NOT_ON_PYPI:
            needed.add(name)
        elif name in ROSDEP_KEYS:
            needed.add(ROSDEP_KEYS[name])
        else:
            problems.append(f"{name} (imported by {', '.join(sorted(files))}): a ROS package, "
                            "a rosdep key in ROSDEP_KEYS, or NO_ROSDEP_KEY?")
    return needed, problems


@pytest.mark.ros
def test_package_xml_declares_exactly_what_the_code_imports():
    needed, problems = required_dependencies(imported_modules(), ament_packages())
    assert problems == []
    have = declared()
    assert needed - have == set(), "imported but not declared in package.xml"
    assert have - needed == set(), "declared in package.xml but imported nowhere"


@pytest.mark.ros
def test_an_undeclared_import_is_caught():
    imports = {**imported_modules(), "nav_msgs": {"x.py"}, "pandas": {"y.py"}}
    needed, problems = required_dependencies(imports, ament_packages())
    assert "nav_msgs" in needed - declared()          # a ROS package (in the venv's index)
    assert any(p.startswith("pandas ") for p in problems)


def test_python_dependencies_are_rosdep_keys_and_pip_only_ones_are_not_declared():
    have = declared()
    assert not {name for name in have if name in NO_ROSDEP_KEY}
    assert {"python3-numpy", "python3-scipy", "python3-torch"} <= have
    assert declared(("test_depend",)) == {"python3-pytest"}
    text = (ROOT / "package.xml").read_text()
    assert all(name in text for name in NO_ROSDEP_KEY), "package.xml says which have no key"


def test_the_message_package_is_a_rosidl_interface_package():
    root = ET.parse(ROOT / "msg_schemas" / "package.xml").getroot()
    assert root.findtext("name") == "o2o_afford_msgs"
    assert root.findtext("export/build_type") == "ament_cmake"
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    assert ET.parse(ROOT / "package.xml").getroot().findtext("export/build_type") == \
        "ament_python"
