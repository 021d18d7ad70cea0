"""The `o2o` console command."""

import subprocess
import sys


def test_help_lists_discovered_subcommands():
    from o2o_core import cli
    names = set(cli.build_parser()._subparsers._group_actions[0].choices)
    out = subprocess.run([sys.executable, "-m", "o2o_core.cli", "--help"],
                         capture_output=True, text=True, check=True).stdout
    for name in names:
        assert name in out


def test_unknown_subcommand_fails():
    r = subprocess.run([sys.executable, "-m", "o2o_core.cli", "no-such-command"],
                       capture_output=True, text=True)
    assert r.returncode != 0
