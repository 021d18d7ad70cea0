"""The ``o2o`` console command.

Every subcommand lives in the module that implements it: a module of a *command package*
that defines ``register(subparsers)``.  ``register`` adds one argparse sub-parser and sets
``func`` (called with the parsed namespace, returns an exit code).  Command modules must
import their heavy dependencies inside ``func`` so that ``o2o --help`` stays fast.  Nothing
is listed here by hand: a subcommand exists exactly when its module does (modules whose
name starts with ``_`` are helpers, not commands).

The command packages are the entries of the entry-point group :data:`GROUP`, each naming
a package (``setup.py``: ``core = o2o_core.commands``, ``datagen = sim_datagen.commands``,
``ros = o2o_afford_ros.commands``); they are visited in entry-point name order, which
fixes the help listing.  So ``o2o_core`` names no package above it: every package
registers its own commands when it is installed.  An entry whose package is not
importable because it is not installed is skipped silently; a command module that fails
to import, or has no ``register``, is left out with one line ``o2o: ...`` on stderr, and
the other commands work as before.

Errors: a ``ValueError``/``FileNotFoundError`` (bad input) raised by a subcommand prints
one line ``o2o <cmd>: error: <message>`` and exits 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from importlib.metadata import EntryPoint, entry_points

#: Entry-point group of the command packages (each entry's value: a package name).
GROUP = "o2o.commands"


def _left_out(what: str, why: str) -> None:
    print(f"o2o: {what} is left out: {why}", file=sys.stderr)


def _not_installed(exc: ModuleNotFoundError, package_name: str) -> bool:
    """Whether ``exc`` says that ``package_name`` itself (or a parent package) is missing."""
    return bool(exc.name) and (package_name + ".").startswith(exc.name + ".")


def _command_modules(points: list[EntryPoint] | None = None):
    """The command modules of every entry of :data:`GROUP` (or of ``points``), in order."""
    if points is None:
        points = list(entry_points(group=GROUP))
        if not points:
            _left_out("every command", f"no package registers entry points in {GROUP!r} "
                      "(install the project: make setup)")
    for point in sorted(points, key=lambda p: p.name):
        try:
            package = importlib.import_module(point.value)
        except ModuleNotFoundError as exc:
            if not _not_installed(exc, point.value):
                _left_out(f"command package {point.value}", f"{type(exc).__name__}: {exc}")
            continue
        except Exception as exc:  # a broken package: say so, keep the other commands
            _left_out(f"command package {point.value}", f"{type(exc).__name__}: {exc}")
            continue
        for info in sorted(pkgutil.iter_modules(getattr(package, "__path__", [])), key=lambda i: i.name):
            if info.name.startswith("_"):
                continue
            name = f"{point.value}.{info.name}"
            try:
                module = importlib.import_module(name)
            except Exception as exc:  # a broken command: say so, keep the others
                _left_out(f"command module {name}", f"{type(exc).__name__}: {exc}")
                continue
            if not callable(getattr(module, "register", None)):
                _left_out(f"command module {name}", "it defines no register(subparsers)")
                continue
            yield module


def build_parser(points: list[EntryPoint] | None = None) -> argparse.ArgumentParser:
    """The top-level parser with every discovered subcommand registered.

    ``points``: the command packages' entry points (default: those installed, :data:`GROUP`).
    """
    parser = argparse.ArgumentParser(
        prog="o2o",
        description="O2O-Afford: learn object-object affordances in simulation and serve them to planners.")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _command_modules(points):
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
