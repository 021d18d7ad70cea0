"""Entry points of ``affordance_node`` and ``affordance_lifecycle_node`` (``ros2 run o2o_afford_ros ...``).

Usage (both executables)::

    affordance_node [-h] [--print-parameters] [--ros-args -p task:=fitting --params-file F.yaml ...]
    affordance_lifecycle_node [-h] [--print-parameters] [--ros-args ...]

``-h/--help`` prints this usage, the ROS arguments it honours and every parameter with its
description, constraint and *resolved* value (declared default, overridden by
``--params-file`` YAML under ``/**: ros__parameters:`` or the node's name, and ``-p name:=value``),
then exits 0.  ``--print-parameters`` prints only the resolved values as a parameter YAML
(what ``--params-file`` reads) and exits 0.  Otherwise it spins the node until Ctrl-C or an
external shutdown, the way ros2/demos nodes do.  ``affordance_lifecycle_node`` spins the
managed node (o2o_afford_ros/lifecycle_node.py), which waits unconfigured for its
``~/change_state`` transitions; a failed configure leaves it running, unconfigured.
"""

from __future__ import annotations

import argparse
import sys

from o2o_afford_ros.params import NODE_NAME, PARAMS, check_all, declare_all, format_value

_ROS_ARGS_HELP = """ROS arguments (after --ros-args; end with --):
  -p NAME:=VALUE          set a parameter (see the list below)
  --params-file FILE      parameter YAML (top key: /** or the node's name, then ros__parameters)
  -r FROM:=TO             remap a topic/service name, e.g. -r scene_cloud:=/camera/points
  -r __node:=NAME         rename the node;  -r __ns:=/NS  push it into a namespace
  --log-level LEVEL       debug | info | warn | error | fatal
"""


PLAIN, LIFECYCLE = "affordance_node", "affordance_lifecycle_node"


def build_arg_parser(prog: str = PLAIN) -> argparse.ArgumentParser:
    """Parser of the non-ROS command-line arguments (ROS ones are stripped first)."""
    managed = (" As a ROS 2 managed node: it starts unconfigured; configure loads the weights, "
               "activate starts the topics and service, deactivate stops them, cleanup frees "
               "the model (~/change_state, ~/get_state).") if prog == LIFECYCLE else ""
    parser = argparse.ArgumentParser(
        prog=prog, add_help=False,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="O2O-Afford perception node: PointCloud2 scene + acting object in, "
                    "per-point affordance, pose suggestions, markers and diagnostics out." + managed,
        epilog=_ROS_ARGS_HELP)
    parser.add_argument("-h", "--help", action="store_true",
                        help="show this help with the resolved parameters and exit")
    parser.add_argument("--print-parameters", action="store_true",
                        help="print the resolved parameters as a --params-file YAML and exit")
    return parser


def resolve_parameters(argv: list[str]) -> tuple[str, dict]:
    """Resolved parameter values under ``argv``'s ROS arguments -> (node name, values).

    Starts a context of its own, declares every parameter on a bare node of the
    executable's name (so YAML files and ``-p`` overrides apply exactly as in the real
    node), reads them back and shuts the context down.
    """
    import rclpy
    from rclpy.node import Node

    context = rclpy.Context()
    rclpy.init(args=argv, context=context)
    try:
        node = Node(NODE_NAME, context=context, start_parameter_services=False,
                    enable_rosout=False)
        try:
            return node.get_fully_qualified_name(), declare_all(node)
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def parameters_yaml(node_name: str, values: dict) -> str:
    """Values rendered as a ROS parameter YAML for node ``node_name``."""
    lines = [f"{node_name.lstrip('/').split('/')[-1]}:", "  ros__parameters:"]
    lines += [f"    {name}: {format_value(value)}" for name, value in values.items()]
    return "\n".join(lines) + "\n"


def help_text(parser: argparse.ArgumentParser, node_name: str, values: dict) -> str:
    """Usage + ROS arguments + one block per parameter with its resolved value."""
    out = [parser.format_help(), f"Parameters of {node_name} (resolved value, constraint):"]
    for spec in PARAMS:
        constraint = spec.constraint_text()
        ro = ", read-only" if spec.read_only else ""
        out.append(f"  {spec.name} = {format_value(values[spec.name])}"
                   f"{f'   [{constraint}{ro}]' if constraint or ro else ''}")
        out.append(f"      {spec.description}")
    return "\n".join(out) + "\n"


def _split_args(argv: list[str]) -> list[str]:
    from rclpy.utilities import remove_ros_args
    return remove_ros_args(args=argv)[1:]


def main(args: list[str] | None = None, lifecycle: bool = False) -> int:
    """Run the node (or print help / parameters); returns the process exit code.

    ``args`` is the full argv including the program name (``sys.argv`` by default);
    ``lifecycle`` runs the managed node (``affordance_lifecycle_node``).
    """
    argv = list(sys.argv if args is None else args)
    prog = LIFECYCLE if lifecycle else PLAIN
    parser = build_arg_parser(prog)
    try:
        options = parser.parse_args(_split_args(argv))
    except SystemExit as exc:  # argparse already printed the problem
        return int(exc.code or 0)
    if options.help or options.print_parameters:
        try:
            node_name, values = resolve_parameters(argv)
        except Exception as exc:  # bad --ros-args / wrong parameter type: one clear line
            print(f"{prog}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 2
        problems = check_all(values)
        if options.help:
            print(help_text(parser, node_name, values), end="")
        elif not problems:  # never hand a script an invalid parameter file
            print(parameters_yaml(node_name, values), end="")
        for problem in problems:
            print(f"{prog}: invalid parameter: {problem}", file=sys.stderr)
        return 2 if problems else 0
    return spin_node(argv, lifecycle)


def spin_node(argv: list[str], lifecycle: bool = False) -> int:
    """Create the node and spin it until Ctrl-C / external shutdown (ros2/demos style).

    One single-threaded executor: the node's callbacks are short (a scene cloud is only
    handed to the worker thread, which predicts), and rclpy's MultiThreadedExecutor
    re-polls its wait set in Python while any callback runs, holding the interpreter
    lock against the worker: measured with ``o2o bench-node`` (docs/PERFORMANCE.md), it
    cut the answers at a 30 Hz input to a third and tripled the latency even at 2 Hz.
    A ``predict`` service call runs on this executor thread (scene clouds arriving
    meanwhile wait in the subscription's queue, newest kept).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from o2o_afford_ros.node import AffordanceNode, NodeStartError

    rclpy.init(args=argv)
    node = None
    code = 0
    try:
        if lifecycle:
            from o2o_afford_ros.lifecycle_node import AffordanceLifecycleNode

            node = AffordanceLifecycleNode()
        else:
            node = AffordanceNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except NodeStartError as exc:
        print(f"{LIFECYCLE if lifecycle else PLAIN}: error: {exc}", file=sys.stderr)
        code = 2
    except RuntimeError:
        # A signal's shutdown can race the executor: it then fails to build its wait set on
        # the shut-down context (rclpy's RCLError, a RuntimeError) instead of raising
        # ExternalShutdownException.  That is a normal exit; anything else is an error.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
