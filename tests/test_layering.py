"""The packages' layers point one way (docs/architecture.md, "Packages and their dependencies").

Every module of ``o2o_core`` imports with ``rclpy``, ``sapien`` and the upper packages
blocked, every module of ``sim_datagen`` with ``rclpy`` and ``o2o_afford_ros`` blocked, and
every module of ``o2o_afford_ros`` with ``sim_datagen`` blocked (the demo's scene generator
imports it inside its functions).  A blocked name raises ImportError from a meta-path
finder installed before anything else is imported, in a fresh interpreter, so this test
process's own modules are untouched.  Optional heavy dependencies that a package may
import at module level (sapien in sim_datagen, torch everywhere) are not blocked.

Inside ``o2o_core`` the parts are layered (docs/architecture.md, "Layers inside o2o_core"):
every import statement of every module, those inside functions included, names only its
own part or a lower one.  That is read from the source (``ast``), since most heavy imports
here are made inside functions and would escape an import-time check.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Run in a fresh interpreter: argv = JSON {"blocked": [...], "packages": [...], "roots": [...]}.
_CHECKER = textwrap.dedent("""
    import importlib, json, sys, traceback
    from pathlib import Path

    spec = json.loads(sys.argv[1])
    blocked = set(spec["blocked"])
    early = sorted(name for name in sys.modules if name.split(".")[0] in blocked)
    if early:
        print(json.dumps({"error": f"imported before the blocker: {early}"}))
        sys.exit(0)

    class Blocker:
        def find_spec(self, fullname, path=None, target=None):
            if fullname.split(".")[0] in blocked:
                raise ImportError(f"{fullname} is blocked by the layering test")
            return None

    sys.meta_path.insert(0, Blocker())
    failures, imported = {}, []
    for root, package in zip(spec["roots"], spec["packages"]):
        sys.path.insert(0, root)
        base = Path(root) / package
        for path in sorted(base.rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            name = ".".join(parts)
            try:
                importlib.import_module(name)
                imported.append(name)
            except BaseException as exc:  # SystemExit included: a module must not exit on import
                failures[name] = f"{type(exc).__name__}: {exc}"
    print(json.dumps({"failures": failures, "imported": imported}))
""")


def import_all(packages: list[str], blocked: list[str], roots: list[str] | None = None) -> dict:
    """Import every module of ``packages`` (found under ``roots``, default the repository)
    in a fresh interpreter with ``blocked`` top-level names unimportable.

    Returns {"failures": {module: "ExcType: message"}, "imported": [module, ...]}.
    """
    roots = roots or [str(REPO)] * len(packages)
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    spec = json.dumps({"blocked": blocked, "packages": packages, "roots": roots})
    proc = subprocess.run([sys.executable, "-c", _CHECKER, spec], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"checker crashed:\n{proc.stderr[-3000:]}"
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "error" not in result, result.get("error")
    return result


def _explain(result: dict) -> str:
    return "\n".join(f"  {name}: {why}" for name, why in sorted(result["failures"].items()))


def test_checker_catches_a_module_that_imports_a_blocked_package(tmp_path):
    package = tmp_path / "layer_probe"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "clean.py").write_text("import json\n")
    (package / "sub" / "__init__.py").write_text("")
    (package / "sub" / "bad.py").write_text("import rclpy.node\n")
    (package / "lazy.py").write_text("def f():\n    import rclpy\n")
    result = import_all(["layer_probe"], ["rclpy"], roots=[str(tmp_path)])
    assert set(result["failures"]) == {"layer_probe.sub.bad"}
    assert "blocked" in result["failures"]["layer_probe.sub.bad"]
    assert {"layer_probe", "layer_probe.clean", "layer_probe.lazy"} <= set(result["imported"])


def test_o2o_core_needs_neither_ros_nor_the_simulator_nor_the_upper_packages():
    result = import_all(["o2o_core"], ["rclpy", "sapien", "sim_datagen", "o2o_afford_ros"])
    assert not result["failures"], "o2o_core modules that need a blocked package:\n" + _explain(result)
    assert {"o2o_core.inference.predictor", "o2o_core.training.trainer", "o2o_core.evaluation.report",
            "o2o_core.benchmarks.inference", "o2o_core.cli"} <= set(result["imported"])
    assert len(result["imported"]) > 50


#: The parts of ``o2o_core`` (a subpackage, or a module directly under ``o2o_core/``; the
#: package's own ``__init__`` is "o2o_core") in layers, lowest first: a part imports only
#: from its own layer or a lower one.
O2O_CORE_LAYERS: tuple[tuple[str, ...], ...] = (
    ("geometry",),
    ("o2o_core", "categories", "tasks", "methods", "config_flags", "cpu_features", "provenance", "native",
     "metrics"),
    ("ops", "data"),
    ("models",),
    ("checkpoint", "scoring"),
    ("inference",),
    ("io",),
    ("training",),
    ("evaluation",),
    ("benchmarks",),
    ("commands", "cli"),
)


def package_imports(package_dir: Path) -> list[tuple[str, int, str, str]]:
    """Every import, at any depth of the code, by which the package at ``package_dir`` imports itself.

    Returns [(file relative to the package's parent, line, importing part, imported part)],
    parts as in :data:`O2O_CORE_LAYERS`; absolute and relative imports alike.
    """
    name = package_dir.name

    def part(dotted: list[str]) -> str:
        if len(dotted) < 2:
            return name
        candidate = dotted[1]
        exists = (package_dir / candidate).is_dir() or (package_dir / f"{candidate}.py").is_file()
        return candidate if exists else name   # else a name defined in the package's __init__

    found = []
    for path in sorted(package_dir.rglob("*.py")):
        rel = path.relative_to(package_dir.parent)
        module = list(rel.with_suffix("").parts)
        package = module[:-1]                      # the package the module is in ...
        if module[-1] == "__init__":
            module = package                       # ... or is
        source = part(module)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name.split(".") for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module.split(".") if node.module else []
                if node.level:
                    base = package[:len(package) - (node.level - 1)] + base
                # ``from o2o_core import a, b`` names the parts a and b
                targets = [base + [alias.name] for alias in node.names] if base == [name] else [base]
            else:
                continue
            for target in targets:
                if target[0] == name:
                    found.append((rel.as_posix(), node.lineno, source, part(target)))
    return found


def layer_violations(package_dir: Path, layers=O2O_CORE_LAYERS) -> list[str]:
    """Imports of a higher layer's part, and parts missing from ``layers``, as messages."""
    level = {part: i for i, layer in enumerate(layers) for part in layer}
    parts = {package_dir.name} | {p.stem for p in package_dir.glob("*.py") if p.stem != "__init__"} | {
        p.name for p in package_dir.iterdir() if (p / "__init__.py").is_file()}
    problems = [f"{package_dir.name}.{p} is in no layer (add it to O2O_CORE_LAYERS and to "
                "docs/architecture.md)" for p in sorted(parts - set(level))]
    for file, line, source, target in package_imports(package_dir):
        if level.get(target, -1) > level.get(source, len(layers)):
            problems.append(f"{file}:{line}: {source} imports {target}, a higher layer")
    return problems


def test_layer_check_catches_back_edges_made_inside_functions(tmp_path):
    package = tmp_path / "o2o_core"
    for sub in ("training", "evaluation"):
        (package / sub).mkdir(parents=True)
        (package / sub / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "evaluation" / "report.py").write_text("from o2o_core.training import loop\n")
    (package / "training" / "loop.py").write_text("def validate():\n    from ..evaluation import report\n")
    (package / "training" / "state.py").write_text("def f():\n    from o2o_core import evaluation\n")
    (package / "training" / "deep.py").write_text("def f():\n    import o2o_core.evaluation.report\n")
    (package / "training" / "ok.py").write_text("from . import loop\nfrom o2o_core.training.loop import validate\n")
    layers = (("o2o_core",), ("training",), ("evaluation",))
    assert sorted(layer_violations(package, layers)) == [
        "o2o_core/training/deep.py:2: training imports evaluation, a higher layer",
        "o2o_core/training/loop.py:2: training imports evaluation, a higher layer",
        "o2o_core/training/state.py:2: training imports evaluation, a higher layer",
    ]
    (package / "extra.py").write_text("")
    assert "o2o_core.extra is in no layer" in " ".join(layer_violations(package, layers))


def test_o2o_core_parts_import_only_their_own_layer_or_lower():
    """In particular training never imports evaluation (evaluation may import training: run
    logs, the convergence rule), and only the commands import the benchmarks."""
    problems = layer_violations(REPO / "o2o_core")
    assert not problems, "o2o_core imports against its layers (docs/architecture.md):\n" + "\n".join(problems)
    edges = {(source, target) for _, _, source, target in package_imports(REPO / "o2o_core")}
    assert {("training", "scoring"), ("evaluation", "training"), ("inference", "native")} <= edges


def test_sim_datagen_needs_no_ros():
    result = import_all(["sim_datagen"], ["rclpy", "o2o_afford_ros"])
    assert not result["failures"], "sim_datagen modules that need rclpy:\n" + _explain(result)
    assert "sim_datagen.envs.base" in result["imported"]


@pytest.mark.ros
def test_node_package_imports_without_the_data_generator():
    if importlib.util.find_spec("rclpy") is None:
        pytest.skip("rclpy is not installed")
    result = import_all(["o2o_afford_ros"], ["sim_datagen"])
    assert not result["failures"], ("o2o_afford_ros modules that need sim_datagen at import:\n"
                                    + _explain(result))
    assert "o2o_afford_ros.node" in result["imported"]
