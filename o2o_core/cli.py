"""The ``o2o`` console command.

Every subcommand lives in the module that implements it: a module in one of the
:data:`COMMAND_PACKAGES` that defines ``register(subparsers)``.  ``register`` adds one
argparse sub-parser and sets ``func`` (called with the parsed namespace, returns an exit
code).  Command modules must import their heavy dependencies inside ``func`` so that
``o2o --help`` stays fast.  Nothing is listed here by hand: a subcommand exists exactly
when its module does.

Errors: a ``ValueError``/``FileNotFoundError`` (bad input) raised by a subcommand prints
one line ``o2o <cmd>: error: <message>`` and exits 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

#: Packages whose modules are scanned for ``register``; order fixes the help listing.
COMMAND_PACKAGES: tuple[str, ...] = (
    "o2o_core.commands", "sim_datagen.commands", "o2o_afford_ros.commands",
)


def _command_modules():
    for package_name in COMMAND_PACKAGES:
        try:
            package = importlib.import_module(package_name)
        except ModuleNotFoundError as exc:
            if exc.name and package_name.startswith(exc.name):
                continue  # that Python package is not installed
            raise
        for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda i: i.name):
            if not info.name.startswith("_"):
                yield importlib.import_module(f"{package_name}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every discovered subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="o2o",
        description="O2O-Afford: learn object-object affordances in simulation and serve them to planners.")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _command_modules():
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``o2o``; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.command is None else 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"o2o {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"o2o {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
