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


def add_scan_flags(flags) -> None:
    """The scan's flags of ``o2o datagen`` and ``o2o audit`` on a :class:`ConfigFlags` table:
    ``--points`` and ``--object-points`` (GenerationConfig's fields, their defaults and help),
    ``--image-size`` and ``--camera-distance`` (the camera's defaults)."""
    from sim_datagen.camera.camera import DEFAULT_DISTANCE
    from sim_datagen.camera.intrinsics import DEFAULT_IMAGE_SIZE
    from sim_datagen.generation.plan import GenerationConfig

    flags.add_fields(GenerationConfig, "n_points", "object_points")
    flags.add_argument("--image-size", type=int, default=DEFAULT_IMAGE_SIZE,
                       help="camera image width = height in pixels (default %(default)s)")
    flags.add_argument("--camera-distance", type=float, default=DEFAULT_DISTANCE,
                       help="metres from the scene centre (default %(default)g)")


def camera_from_args(args, backend: str) -> dict:
    """The camera dict of GenerationConfig / AuditConfig from :func:`add_scan_flags`' flags.

    Raises ValueError on an image smaller than 8 x 8 pixels or a distance <= 0.
    """
    if args.image_size < 8:
        raise ValueError(f"--image-size must be >= 8, got {args.image_size}")
    if not args.camera_distance > 0:
        raise ValueError(f"--camera-distance must be > 0, got {args.camera_distance}")
    return {"backend": backend, "distance": args.camera_distance,
            "width": args.image_size, "height": args.image_size}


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
