"""One Python distribution (ament_python style) installing o2o_core, sim_datagen and
o2o_afford_ros, the `o2o` console command, and the ament index entries that
`ros2 run o2o_afford_ros affordance_node` (and `affordance_lifecycle_node`) resolve
(README.md, "Using it from ROS 2")."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "o2o_afford_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Object-object affordance learning in simulation, served as a ROS 2 node",
    packages=find_packages(include=["o2o_core*", "sim_datagen*", "o2o_afford_ros*"]),
    package_data={"o2o_core": ["weights/*.safetensors", "weights/*.json"],
                  "o2o_afford_ros.demo": ["data/*.ply", "data/*.json"]},
    license="Apache-2.0",
    python_requires=">=3.11",
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/rviz", glob("rviz/*.rviz")),
        (f"lib/{PACKAGE}", ["scripts/affordance_node", "scripts/affordance_lifecycle_node"]),
    ],
    entry_points={
        "console_scripts": ["o2o = o2o_core.cli:main"],
        # Packages of `o2o` subcommands (o2o_core/cli.py), visited in name order.
        "o2o.commands": [
            "core = o2o_core.commands",
            "datagen = sim_datagen.commands",
            "ros = o2o_afford_ros.commands",
        ],
    },
)
