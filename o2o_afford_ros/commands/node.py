"""``o2o node``: run the affordance node (same as ``ros2 run o2o_afford_ros affordance_node``).

Everything after ``o2o node`` is handed to the node's entry point unchanged, so
``o2o node --help`` and ``o2o node --ros-args -p task:=fitting`` behave like the executable.
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add the ``node`` sub-parser."""
    parser = subparsers.add_parser(
        "node", add_help=False, prefix_chars="+",  # every -x/--y goes to the node unparsed
        help="run the ROS 2 affordance node (arguments as for affordance_node; --help lists them)",
        description="Run the ROS 2 affordance node.")
    parser.add_argument("node_args", nargs=argparse.REMAINDER,
                        help="arguments of affordance_node, e.g. --help or --ros-args -p task:=fitting")
    parser.set_defaults(func=_run)


def _run(args) -> int:
    from o2o_afford_ros.node_main import main

    return main(["affordance_node", *args.node_args])
