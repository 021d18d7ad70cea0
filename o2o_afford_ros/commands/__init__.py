"""Subcommands of `o2o` (see o2o_core/cli.py): one module each, with register(subparsers)."""
