"""Argument parsing shared by the data-generation commands (not a command itself)."""

from __future__ import annotations

import json


def parse_env_config(text: str) -> dict:
    """The ``--env-config`` value (a JSON object of task-environment options) as a dict.

    Raises ValueError naming the problem when ``text`` is not JSON or not a JSON object.
    """
    try:
        env_config = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--env-config is not valid JSON: {exc}") from None
    if not isinstance(env_config, dict):
        raise ValueError("--env-config must be a JSON object")
    return env_config


def add_catalog_arguments(parser) -> None:
    """``--catalog FILE_OR_DIR`` and ``--procedural/--no-procedural`` (``o2o datagen``, ``o2o audit``)."""
    import argparse

    parser.add_argument("--catalog", default=None, metavar="FILE_OR_DIR",
                        help="draw scenes and acting objects from this YAML catalogue or folder of real assets "
                             "where it has the category (docs/tutorial_own_objects.md); entries that fail to "
                             "load are reported and skipped")
    parser.add_argument("--procedural", action=argparse.BooleanOptionalAction, default=True,
                        help="with --catalog: procedural assets fill the categories the catalogue lacks "
                             "(default); --no-procedural: only the catalogue's categories")


def catalog_from_args(args, command: str) -> dict | None:
    """The run's catalogue spec (:mod:`sim_datagen.generation.catalog_spec`) or None.

    Every unusable entry is printed once on stderr, then one line naming the categories
    the split takes from the catalogue and from the procedural library.  ValueError when
    the catalogue gives the task nothing to draw on the split.
    """
    import sys

    if args.catalog is None:
        if not args.procedural:
            raise ValueError("--no-procedural needs --catalog (without it there is nothing to draw from)")
        return None
    from sim_datagen.generation.catalog_spec import resolve_catalog, split_summary

    spec = resolve_catalog(args.catalog, procedural=args.procedural)
    for s in spec["skipped"]:
        print(f"o2o {command}: skipped catalogue entry {s['path']}: {s['reason']}", file=sys.stderr)
    print(f"o2o {command}: {split_summary(spec, args.task, args.split)}", file=sys.stderr)
    return spec
