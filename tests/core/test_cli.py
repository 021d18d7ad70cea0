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


def _choices(parser) -> set[str]:
    return set(parser._subparsers._group_actions[0].choices)


def test_every_command_module_of_the_installed_packages_is_a_subcommand():
    """The project registers its three command packages (setup.py, entry-point group
    o2o.commands); every non-helper module of each becomes a subcommand, none left out."""
    import importlib
    import pkgutil
    from importlib.metadata import entry_points

    from o2o_core import cli
    packages = {point.value for point in entry_points(group=cli.GROUP)}
    assert {"o2o_core.commands", "sim_datagen.commands", "o2o_afford_ros.commands"} <= packages
    modules = [info.name for name in packages
               for info in pkgutil.iter_modules(importlib.import_module(name).__path__)
               if not info.name.startswith("_")]
    assert {"train", "eval", "bench", "bench-train", "datagen", "node"} <= _choices(cli.build_parser())
    assert len(_choices(cli.build_parser())) == len(modules)
    r = subprocess.run([sys.executable, "-m", "o2o_core.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == ""


def test_a_package_not_installed_is_absent_and_a_broken_command_says_why(tmp_path, monkeypatch, capsys):
    from importlib.metadata import EntryPoint

    from o2o_core import cli
    package = tmp_path / "o2o_probe_commands"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "good.py").write_text(
        "def register(sub):\n    p = sub.add_parser('probe-good')\n    p.set_defaults(func=lambda args: 7)\n")
    (package / "broken.py").write_text("import o2o_probe_missing_dependency\n")
    (package / "unregistered.py").write_text("X = 1\n")
    (package / "_helper.py").write_text("raise RuntimeError('a helper module is never imported')\n")
    broken_package = tmp_path / "o2o_probe_broken_package"
    broken_package.mkdir()
    (broken_package / "__init__.py").write_text("import o2o_probe_missing_dependency\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    points = [EntryPoint("probe", "o2o_probe_commands", cli.GROUP),
              EntryPoint("absent", "o2o_probe_not_installed.commands", cli.GROUP),
              EntryPoint("broken", "o2o_probe_broken_package", cli.GROUP)]
    parser = cli.build_parser(points)
    assert _choices(parser) == {"probe-good"}
    assert parser.parse_args(["probe-good"]).func(None) == 7
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "o2o: command package o2o_probe_broken_package is left out: ModuleNotFoundError: "
        "No module named 'o2o_probe_missing_dependency'",
        "o2o: command module o2o_probe_commands.broken is left out: ModuleNotFoundError: "
        "No module named 'o2o_probe_missing_dependency'",
        "o2o: command module o2o_probe_commands.unregistered is left out: it defines no "
        "register(subparsers)",
    ]


def test_no_registered_command_package_is_reported(monkeypatch, capsys):
    from o2o_core import cli
    monkeypatch.setattr(cli, "entry_points", lambda group: [])
    assert _choices(cli.build_parser()) == set()
    assert "no package registers entry points in 'o2o.commands'" in capsys.readouterr().err


def test_help_imports_no_torch():
    """`o2o --help` and every subcommand's --help build from the torch-free vocabulary
    (tasks, methods, presets, config flags): a command module that imports torch at
    registration would make every `o2o` call pay for it."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from o2o_core.cli import build_parser\n"
            "parser = build_parser()\n"
            "for name in ('train', 'bench-train', 'eval', 'predict', 'calibrate'):\n"
            "    try:\n"
            "        parser.parse_args([name, '--help'])\n"
            "    except SystemExit:\n"
            "        pass\n"
            "print('torch' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "False"
