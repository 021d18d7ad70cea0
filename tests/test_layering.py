"""The packages' layers point one way (docs/architecture.md, "Packages and their dependencies").

Every module of ``o2o_core`` imports with ``rclpy``, ``sapien`` and the upper packages
blocked, every module of ``sim_datagen`` with ``rclpy`` and ``o2o_afford_ros`` blocked, and
every module of ``o2o_afford_ros`` with ``sim_datagen`` blocked (the demo's scene generator
imports it inside its functions).  A blocked name raises ImportError from a meta-path
finder installed before anything else is imported, in a fresh interpreter, so this test
process's own modules are untouched.  Optional heavy dependencies that a package may
import at module level (sapien in sim_datagen, torch everywhere) are not blocked.
"""

from __future__ import annotations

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
    assert "o2o_core.inference.predictor" in result["imported"]
    assert len(result["imported"]) > 50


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
