"""The packages' layers point one way (docs/architecture.md, "Packages and their dependencies").

Every module of ``o2o_core`` imports with ``rclpy``, ``sapien`` and the upper packages
blocked, every module of ``sim_datagen`` with ``rclpy`` and ``o2o_afford_ros`` blocked, and
every module of ``o2o_afford_ros`` with ``sim_datagen`` blocked (the demo's scene generator
imports it inside its functions); ``experiments`` (the results run, not installed) is
blocked for all three, and no import statement of theirs, at any depth, names it.  A blocked name raises ImportError from a meta-path
finder installed before anything else is imported, in a fresh interpreter, so this test
process's own modules are untouched.  Optional heavy dependencies that a package may
import at module level (sapien in sim_datagen, torch everywhere) are not blocked.

Inside ``o2o_core`` the parts are layered (docs/architecture.md, "Layers inside o2o_core"):
every import statement of every module, those inside functions included, names only its
own part or a lower one.  That is read from the source (``ast``), since most heavy imports
here are made inside functions and would escape an import-time check.

``o2o_afford_ros`` is read the same way: its root modules are exactly the running node (what
its entry points import, never its demo/, tools/ or commands/), sim_datagen is imported
only inside the functions of the simulating tools and the demo's scene generator, and rclpy
only by the modules that create ROS entities.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import shutil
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
    result = import_all(["o2o_core"], ["rclpy", "sapien", "sim_datagen", "o2o_afford_ros", "experiments"])
    assert not result["failures"], "o2o_core modules that need a blocked package:\n" + _explain(result)
    assert {"o2o_core.inference.predictor", "o2o_core.training.trainer", "o2o_core.evaluation.report",
            "o2o_core.benchmarks.inference", "o2o_core.cli"} <= set(result["imported"])
    assert len(result["imported"]) > 50


#: The parts of ``o2o_core`` (a subpackage, or a module directly under ``o2o_core/``; the
#: package's own ``__init__`` is "o2o_core") in layers, lowest first: a part imports only
#: from its own layer or a lower one.
O2O_CORE_LAYERS: tuple[tuple[str, ...], ...] = (
    ("geometry", "platform", "native"),
    ("o2o_core", "categories", "tasks", "methods", "presets", "config_flags"),
    ("ops", "data"),
    ("models",),
    ("inference",),
    ("io",),
    ("evaluation",),
    ("training",),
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


def imports_of(package_dir: Path, name: str) -> list[str]:
    """``file:line`` of every import statement under ``package_dir`` (any depth of the code,
    absolute imports) that names the top-level package ``name``."""
    found = []
    for path in sorted(package_dir.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                targets = [node.module]
            else:
                continue
            if any(t.split(".")[0] == name for t in targets):
                found.append(f"{path.relative_to(package_dir.parent).as_posix()}:{node.lineno}")
    return found


def test_the_import_scan_sees_imports_made_inside_functions(tmp_path):
    package = tmp_path / "probe"
    package.mkdir()
    (package / "top.py").write_text("import experiments.summary\n")
    (package / "lazy.py").write_text("def f():\n    from experiments.records_io import Records\n")
    (package / "ok.py").write_text("import experiments_other\nfrom .experiments import x\n")
    assert imports_of(package, "experiments") == ["probe/lazy.py:2", "probe/top.py:1"]


@pytest.mark.parametrize("package", ["o2o_core", "sim_datagen", "o2o_afford_ros"])
def test_the_library_never_imports_the_experiments(package):
    """The results run (experiments/) imports the library, never the other way round, not
    even inside a function: the installed packages do not ship experiments/."""
    found = imports_of(REPO / package, "experiments")
    assert not found, f"{package} imports experiments/ (docs/architecture.md):\n" + "\n".join(found)


def test_o2o_core_parts_import_only_their_own_layer_or_lower():
    """In particular evaluation never imports training (training's validation scores with
    ``evaluation.scoring`` and measures with ``evaluation.metrics``, as ``o2o eval`` does), and
    only the commands import the benchmarks."""
    problems = layer_violations(REPO / "o2o_core")
    assert not problems, "o2o_core imports against its layers (docs/architecture.md):\n" + "\n".join(problems)
    edges = {(source, target) for _, _, source, target in package_imports(REPO / "o2o_core")}
    assert {("training", "evaluation"), ("evaluation", "inference"), ("inference", "native")} <= edges


def test_sim_datagen_needs_no_ros():
    result = import_all(["sim_datagen"], ["rclpy", "o2o_afford_ros", "experiments"])
    assert not result["failures"], "sim_datagen modules that need rclpy:\n" + _explain(result)
    assert "sim_datagen.envs.base" in result["imported"]


@pytest.mark.ros
def test_node_package_imports_without_the_data_generator():
    if importlib.util.find_spec("rclpy") is None:
        pytest.skip("rclpy is not installed")
    result = import_all(["o2o_afford_ros"], ["sim_datagen", "experiments"])
    assert not result["failures"], ("o2o_afford_ros modules that need sim_datagen at import:\n"
                                    + _explain(result))
    assert "o2o_afford_ros.node" in result["imported"]


#: The running node: the modules at ``o2o_afford_ros``'s root (what ``ros2 run`` and the
#: launch file start, and what those import).  Its demo lives in ``o2o_afford_ros/demo/``,
#: its tools in ``o2o_afford_ros/tools/``, the ``o2o`` subcommands in ``commands/``.
NODE_MODULES = frozenset({
    "node", "node_main", "lifecycle_node", "params", "pointcloud2", "inputs", "pipeline", "geometry",
    "latest", "messages", "markers", "diagnostics", "tf_buffer", "tf_listener", "predictor_cache"})
#: The node's entry points (scripts/affordance_node, scripts/affordance_lifecycle_node, launch/).
NODE_ENTRY_POINTS = ("node_main", "lifecycle_node")
#: The modules of ``o2o_afford_ros`` that import rclpy (at any depth): those that create ROS
#: entities.  The message builders import message types only, the rest is plain Python.
RCLPY_MODULES = frozenset({
    "node", "node_main", "lifecycle_node", "tf_listener", "demo.client", "tools.replay", "tools.bench_node"})
#: The only modules of ``o2o_afford_ros`` that import sim_datagen, each inside its functions
#: only: ``o2o eval-suggestions`` (it simulates the node's suggestions; its summary takes the
#: Wilson interval from sim_datagen.generation.pilot) and the demo's scene generator.
SIM_DATAGEN_MODULES = frozenset({"tools.suggestion_eval", "demo.scenes"})


def module_imports(package_dir: Path) -> list[tuple[str, int, str, bool]]:
    """Every import statement of the package at ``package_dir``, at any depth of the code.

    Returns [(importing module relative to the package, e.g. "demo.client" or "" for the
    package's __init__, line, imported dotted name, whether inside a function)]; relative
    imports are resolved, ``from a import b`` is reported as "a.b".
    """
    found = []
    for path in sorted(package_dir.rglob("*.py")):
        parts = list(path.relative_to(package_dir.parent).with_suffix("").parts)
        package = parts[:-1]
        if parts[-1] == "__init__":
            parts = package
        module = ".".join(parts[1:])
        todo = [(ast.parse(path.read_text(), str(path)), False)]
        while todo:
            node, in_function = todo.pop()
            if isinstance(node, ast.Import):
                found.extend((module, node.lineno, a.name, in_function) for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module.split(".") if node.module else []
                if node.level:
                    base = package[:len(package) - (node.level - 1)] + base
                found.extend((module, node.lineno, ".".join([*base, a.name]), in_function) for a in node.names)
            inner = in_function or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            todo.extend((child, inner) for child in ast.iter_child_nodes(node))
    return sorted(found, key=lambda f: (f[0], f[1], f[2]))


def _own_module(package_dir: Path, dotted: str) -> str | None:
    """The module of the package at ``package_dir`` that ``dotted`` names (relative to the
    package, "" for its __init__), or None when it names another package."""
    parts = dotted.split(".")
    if parts[0] != package_dir.name:
        return None
    parts = parts[1:]
    while parts and not ((package_dir.joinpath(*parts).with_suffix(".py")).is_file()
                         or (package_dir.joinpath(*parts) / "__init__.py").is_file()):
        parts = parts[:-1]                     # "o2o_afford_ros.node.AffordanceNode" -> "node"
    return ".".join(parts)


def node_closure(package_dir: Path, entry_points=NODE_ENTRY_POINTS) -> set[str]:
    """The package's modules that ``entry_points`` import, directly or through each other,
    at any depth of the code (the entry points included)."""
    edges: dict[str, set[str]] = {}
    for module, _, dotted, _ in module_imports(package_dir):
        target = _own_module(package_dir, dotted)
        if target is not None:
            edges.setdefault(module, set()).add(target)
    seen, todo = set(), list(entry_points)
    while todo:
        module = todo.pop()
        if module not in seen:
            seen.add(module)
            todo.extend(edges.get(module, ()))
    return seen - {""}


def node_layout_problems(package_dir: Path) -> list[str]:
    """What breaks the rules above in the package at ``package_dir``, as messages."""
    problems = []
    root = {p.stem for p in package_dir.glob("*.py") if p.stem != "__init__"}
    if root != NODE_MODULES:
        problems.append(f"the root modules are not the node's: extra {sorted(root - NODE_MODULES)}, "
                        f"missing {sorted(NODE_MODULES - root)} (a demo module goes to demo/, a tool to tools/)")
    closure = node_closure(package_dir)
    if closure != NODE_MODULES:
        problems.append(f"the running node ({', '.join(NODE_ENTRY_POINTS)} and what they import) imports "
                        f"{sorted(closure - NODE_MODULES)} beyond the root and leaves "
                        f"{sorted(NODE_MODULES - closure)} of the root unused")
    rclpy_users = set()
    for module, line, dotted, in_function in module_imports(package_dir):
        top = dotted.split(".")[0]
        if top == "rclpy":
            rclpy_users.add(module)
        if top == "sim_datagen" and (module not in SIM_DATAGEN_MODULES or not in_function):
            where = "inside a function" if in_function else "at module level"
            problems.append(f"{package_dir.name}.{module}:{line} imports {dotted} {where}")
    if rclpy_users != RCLPY_MODULES:
        problems.append(f"rclpy is imported by {sorted(rclpy_users)}, not by exactly {sorted(RCLPY_MODULES)} "
                        "(the modules that create ROS entities)")
    return problems


def test_node_layout_check_catches_a_sim_datagen_import_and_a_stray_module(tmp_path):
    package = tmp_path / "o2o_afford_ros"
    shutil.copytree(REPO / "o2o_afford_ros", package, ignore=shutil.ignore_patterns("__pycache__", "data"))
    assert node_layout_problems(package) == []
    pipeline = package / "pipeline.py"
    clean = pipeline.read_text()
    pipeline.write_text(clean + "\n\ndef _later():\n    from sim_datagen.envs import make_env\n")
    assert node_layout_problems(package) == [
        f"o2o_afford_ros.pipeline:{len(clean.splitlines()) + 4} imports sim_datagen.envs.make_env inside a function"]
    pipeline.write_text("import sim_datagen.assets\n" + clean)
    assert node_layout_problems(package) == ["o2o_afford_ros.pipeline:1 imports sim_datagen.assets at module level"]
    pipeline.write_text(clean)
    bag = package / "tools" / "bag.py"
    bag.write_text(bag.read_text() + "\n\ndef _f():\n    import sim_datagen\n")
    assert len(node_layout_problems(package)) == 1
    bag.write_text(bag.read_text().replace("\n\ndef _f():\n    import sim_datagen\n", ""))
    (package / "tools" / "replay.py").rename(package / "replay.py")       # a tool back at the root
    problems = node_layout_problems(package)
    assert len(problems) == 2 and "extra ['replay']" in problems[0]
    assert "'node_main', 'replay', 'tf_listener'" in problems[1]       # rclpy: replay, not tools.replay
    (package / "replay.py").rename(package / "tools" / "replay.py")
    assert node_layout_problems(package) == []
    (package / "node.py").write_text((package / "node.py").read_text() + "\nfrom o2o_afford_ros.demo import client\n")
    problems = node_layout_problems(package)
    assert len(problems) == 1 and "imports ['demo.client'] beyond the root" in problems[0]


def test_the_package_root_is_the_running_node_and_only_the_simulating_tools_need_sim_datagen():
    """The root holds exactly the node, which imports nothing from demo/, tools/ or
    commands/; sim_datagen only inside the functions of SIM_DATAGEN_MODULES (the running node,
    the other tools and the commands never); rclpy only in RCLPY_MODULES."""
    problems = node_layout_problems(REPO / "o2o_afford_ros")
    assert not problems, "o2o_afford_ros against its layout (docs/architecture.md):\n" + "\n".join(problems)
