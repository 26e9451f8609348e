"""The core is pure: no rclpy, no pybullet, no clock (issue 3, "Tests this issue adds").

* Every core module is imported in a fresh interpreter with an import hook that blocks
  and records any import of rclpy or pybullet (a ``try: import rclpy`` cannot hide it),
  and sys.modules is checked afterwards: nothing of rclpy/pybullet and none of the
  package's ROS/simulator parts (ros/, launch/, sim/, bag/, report/, runner.py) may be
  loaded, directly or transitively.
* The core modules are listed explicitly, and every other top-level module or package
  of fcp_gait_ros is discovered and checked too, so a new module is core unless it is
  one of the shells above.
* Imports inside functions are caught by a static (AST) check of the same modules.
* The core never reads a clock: time enters as an argument (ticks).  A module that
  imports ``time``/``datetime`` or names a clock function fails, unless it is in
  CLOCK_ALLOWED with the reason.
"""
from __future__ import annotations

import ast
import io
import json
import subprocess
import sys
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "fcp_gait_ros"

#: The paper's logic (issue 3): pure Python/numpy.
CORE_MODULES = (
    "config", "frames", "kinematics", "control_area", "modes", "allocation", "messages",
    "automaton", "controller", "operator_logic", "lockstep", "metrics", "pose",
    "kinematic_plant", "verify",
)
#: The shells around the core, which may use ROS 2 or PyBullet (issue 3's list), and the
#: tooling added since (bench/: benchmarks of the physics and the layouts; demo.py: the
#: README's demo, which runs the graph in subprocesses).  Every other module is core.
SHELLS = ("ros", "launch", "sim", "bag", "report", "runner", "bench", "demo")
BLOCKED = ("rclpy", "pybullet", "pybullet_data", "pybullet_utils", "pybullet_envs")

#: Core-side modules that read a clock, and why that does not reach the control.
CLOCK_ALLOWED = {
    "verify": ("reports the harness run's own wall time (wall_time_s); the loop it runs gets ticks only",
               {"import time", "perf_counter"}),
}
CLOCK_NAMES = {"perf_counter", "perf_counter_ns", "monotonic", "monotonic_ns", "process_time",
               "process_time_ns", "thread_time", "time_ns", "clock_gettime", "clock_gettime_ns",
               "datetime", "localtime", "gmtime", "strftime", "ctime", "asctime"}
CLOCK_MODULES = {"time", "datetime"}

_PROBE = r"""
import importlib, importlib.abc, json, sys
BLOCKED = {blocked!r}
attempts = []
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            attempts.append(name)
            raise ImportError("blocked by test_core_purity: " + name)
        return None
preloaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
sys.meta_path.insert(0, Block())
for p in {paths!r}:
    sys.path.insert(0, p)
error = None
try:
    importlib.import_module({module!r})
except BaseException as exc:
    error = repr(exc)
print(json.dumps({{"attempts": attempts, "preloaded": preloaded, "error": error,
    "loaded": sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED),
    "package": sorted(m for m in sys.modules if m.startswith("fcp_gait_ros"))}}))
"""


def _dotted(path: Path) -> str:
    rel = path.relative_to(PACKAGE).with_suffix("")
    parts = [p for p in rel.parts if p != "__init__"]
    return ".".join(parts)


def discovered_core_modules() -> list[str]:
    """Every module of fcp_gait_ros outside the shells (top-level modules and packages,
    recursively), relative dotted names."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if "__pycache__" in rel.parts:
            continue
        top = rel.parts[0].removesuffix(".py")
        if top in SHELLS or rel.name == "__main__.py":
            continue
        name = _dotted(path)
        if name:
            found.append(name)
    return found


def all_core_modules() -> list[str]:
    return sorted(set(CORE_MODULES) | set(discovered_core_modules()))


def _source(module: str) -> Path:
    path = PACKAGE.joinpath(*module.split(".")).with_suffix(".py")
    return path if path.exists() else PACKAGE.joinpath(*module.split("."), "__init__.py")


def _start_probe(module: str, paths: tuple[str, ...] = ()) -> subprocess.Popen:
    code = _PROBE.format(blocked=BLOCKED, paths=(str(ROOT), *paths), module=module)
    return subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish_probe(name: str, proc: subprocess.Popen) -> dict:
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, f"probe of {name} crashed:\n{stderr}"
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def probes() -> dict[str, dict]:
    """Each core module imported in its own fresh interpreter (run in parallel)."""
    procs = {m: _start_probe(f"fcp_gait_ros.{m}") for m in all_core_modules()}
    return {m: _finish_probe(m, proc) for m, proc in procs.items()}


def test_every_listed_core_module_exists():
    for m in CORE_MODULES:
        assert (PACKAGE / f"{m}.py").exists(), f"fcp_gait_ros/{m}.py is listed as core but missing"


def test_discovery_finds_the_listed_modules_and_no_shell():
    found = set(discovered_core_modules())
    assert set(CORE_MODULES) <= found
    assert not any(m.split(".")[0] in SHELLS for m in found)


def test_probe_detects_rclpy_and_pybullet(tmp_path):
    """The check can fail: a transitive PyBullet import (runner -> sim.physics) and an
    rclpy import hidden in try/except are both seen."""
    (tmp_path / "sneaky_core.py").write_text(
        "try:\n    import rclpy\nexcept ImportError:\n    rclpy = None\n")
    runner = _start_probe("fcp_gait_ros.runner")
    sneaky = _start_probe("sneaky_core", (str(tmp_path),))
    runner, sneaky = _finish_probe("runner", runner), _finish_probe("sneaky_core", sneaky)
    assert any(a.startswith("pybullet") for a in runner["attempts"]), runner
    assert sneaky["attempts"] == ["rclpy"] and sneaky["error"] is None, sneaky


@pytest.mark.parametrize("module", all_core_modules())
def test_core_module_imports_neither_rclpy_nor_pybullet(probes, module):
    probe = probes[module]
    assert probe["preloaded"] == [], f"{probe['preloaded']} already loaded at interpreter start"
    assert probe["attempts"] == [], f"fcp_gait_ros.{module} tried to import {probe['attempts']}"
    assert probe["error"] is None, f"fcp_gait_ros.{module} failed to import: {probe['error']}"
    assert probe["loaded"] == []
    shells = [m for m in probe["package"] if m.split(".")[1:2] and m.split(".")[1] in SHELLS]
    assert shells == [], f"fcp_gait_ros.{module} pulls in the shell modules {shells}"


def _imports(tree: ast.AST) -> list[tuple[str, int]]:
    """(absolute module name, line) of every import statement, at any depth."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:                         # relative: resolve against the package
                out.append(("fcp_gait_ros." + (node.module or ""), node.lineno))
            else:
                out.append((node.module or "", node.lineno))
                if node.module == "fcp_gait_ros":
                    out += [(f"fcp_gait_ros.{a.name}", node.lineno) for a in node.names]
    return out


def forbidden_imports(path: Path) -> list[str]:
    bad = []
    for name, line in _imports(ast.parse(path.read_text(), str(path))):
        parts = name.split(".")
        if parts[0] in BLOCKED or (parts[0] == "fcp_gait_ros" and len(parts) > 1 and parts[1] in SHELLS):
            bad.append(f"{path.name}:{line}: {name}")
    return bad


def test_static_scan_finds_lazy_imports(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("def f():\n    import pybullet as p\n    from fcp_gait_ros.sim import physics\n"
                      "    from fcp_gait_ros import ros\n    return p\n")
    assert len(forbidden_imports(sample)) == 3


@pytest.mark.parametrize("module", all_core_modules())
def test_no_import_of_ros_or_physics_anywhere_in_the_source(module):
    """Also imports inside functions, which importing the module does not execute."""
    assert forbidden_imports(_source(module)) == []


def clock_reads(path: Path) -> list[str]:
    """Where a module's code (not its strings or comments) imports or names a clock."""
    source = path.read_text()
    hits = [f"{path.name}:{line}: import {name}" for name, line in _imports(ast.parse(source))
            if name.split(".")[0] in CLOCK_MODULES]
    tokens = [t for t in tokenize.generate_tokens(io.StringIO(source).readline)
              if t.type in (tokenize.NAME, tokenize.OP)]
    for k, tok in enumerate(tokens):
        if tok.type != tokenize.NAME:
            continue
        if tok.string in CLOCK_NAMES:
            hits.append(f"{path.name}:{tok.start[0]}: {tok.string}")
        elif (tok.string == "time" and k + 2 < len(tokens) and tokens[k + 1].string == "."
              and tokens[k + 2].string == "time"):
            hits.append(f"{path.name}:{tok.start[0]}: time.time")
    return hits


def test_clock_scan_finds_clock_reads(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text('"""perf_counter in a docstring is fine."""\n'
                      "from time import perf_counter_ns  # a clock\n"
                      "import datetime\nx = time.time()\n")
    hits = clock_reads(sample)
    assert any("import time" in h for h in hits) and any("import datetime" in h for h in hits)
    assert any("time.time" in h for h in hits) and any("perf_counter_ns" in h for h in hits)
    assert not any(":1:" in h for h in hits)


@pytest.mark.parametrize("module", all_core_modules())
def test_core_never_reads_a_clock(module):
    hits = clock_reads(_source(module))
    reason, allowed = CLOCK_ALLOWED.get(module, ("", set()))
    unexpected = [h for h in hits if h.split(": ", 1)[1] not in allowed]
    assert unexpected == [], f"fcp_gait_ros.{module} reads a clock; time enters the core as ticks"


def test_the_control_path_does_not_import_the_clock_allowed_modules(probes):
    """The allow-listed modules sit outside the control loop: none of the logic imports them."""
    for module in ("automaton", "controller", "lockstep", "operator_logic", "kinematic_plant", "metrics"):
        loaded = {m.removeprefix("fcp_gait_ros.") for m in probes[module]["package"]}
        assert not loaded & set(CLOCK_ALLOWED), (module, loaded & set(CLOCK_ALLOWED))
