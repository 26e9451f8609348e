"""The package's floors: what each sub-package may import, and a pure core.

* ``fcp_gait_ros/core/`` is the paper: every module there is imported in a fresh
  interpreter with an import hook that blocks and records any import of rclpy, pybullet
  or matplotlib (a ``try: import rclpy`` cannot hide it), and nothing of the project
  outside ``core/`` may be loaded by it, directly or transitively.  ``harness/`` (the
  idealised body) likewise, with core.
* Every module's project imports, at any depth (also inside functions, which importing
  does not execute), must be in ``LAYERS`` for its sub-package: imports point down.
* No import cycle between project modules, counting function-level imports.
* Imports are at module level; one inside a function (to keep a heavy optional library
  such as rclpy or PyBullet out of a module imported without it) says why in a comment.
* The core never reads a clock: time enters as an argument (ticks).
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

#: sub-package -> the sub-packages its modules may import (besides itself), bottom to top.
LAYERS = {
    "core": set(),
    "harness": {"core"},
    "sim": {"core"},
    "ros": {"core", "sim"},
    "bag": {"core", "sim", "ros"},
    "campaign": {"core", "sim"},
    "report": {"core", "sim", "bag", "campaign"},
    "launch": {"core", "harness", "sim", "ros", "bag", "report", "campaign"},
    "bench": {"core", "sim", "ros", "bag", "report", "launch", "campaign"},
}
#: Libraries the pure floors must never load.
BLOCKED = ("rclpy", "pybullet", "pybullet_data", "pybullet_utils", "pybullet_envs", "matplotlib")
PURE = ("core", "harness")

#: Pure-floor modules that read a clock, and why that does not reach the control.
CLOCK_ALLOWED = {
    "harness.verify": ("reports the harness run's own wall time (wall_time_s); the loop it runs gets ticks only",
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
            raise ImportError("blocked by test_layers: " + name)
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
    return ".".join(p for p in rel.parts if p != "__init__")


def modules() -> list[str]:
    """Every module of fcp_gait_ros, dotted relative to the package (``core.modes``)."""
    return sorted(_dotted(p) for p in PACKAGE.rglob("*.py")
                  if "__pycache__" not in p.parts and _dotted(p))


def modules_of(floor: str) -> list[str]:
    return [m for m in modules() if m.split(".")[0] == floor]


def _source(module: str) -> Path:
    path = PACKAGE.joinpath(*module.split(".")).with_suffix(".py")
    return path if path.exists() else PACKAGE.joinpath(*module.split("."), "__init__.py")


def _imports(tree: ast.AST, module: str = "") -> list[tuple[str, int]]:
    """(absolute module name, line) of every import statement, at any depth."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:                         # relative: resolve against the module's package
                base = ("fcp_gait_ros." + module).split(".")[:-node.level]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.append((name, node.lineno))
            out += [(f"{name}.{a.name}", node.lineno) for a in node.names
                    if _is_project_module(f"{name}.{a.name}")]
    return out


def _is_project_module(name: str) -> bool:
    parts = name.split(".")
    if parts[0] != "fcp_gait_ros":
        return False
    rel = PACKAGE.joinpath(*parts[1:])
    return rel.with_suffix(".py").exists() or (rel / "__init__.py").exists()


def project_imports(module: str) -> list[tuple[str, int]]:
    """(project module relative name, line) of every project import of ``module``."""
    out = []
    for name, line in _imports(ast.parse(_source(module).read_text()), module):
        if name.split(".")[0] == "fcp_gait_ros" and name != "fcp_gait_ros" and _is_project_module(name):
            out.append((name.removeprefix("fcp_gait_ros."), line))
    return out


def layer_violations(module: str) -> list[str]:
    floor = module.split(".")[0]
    allowed = LAYERS.get(floor, set()) | {floor}
    return [f"{module}:{line} imports {target}" for target, line in project_imports(module)
            if target.split(".")[0] not in allowed]


def _start_probe(module: str, paths: tuple[str, ...] = ()) -> subprocess.Popen:
    code = _PROBE.format(blocked=BLOCKED, paths=(str(ROOT), *paths), module=module)
    return subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish_probe(name: str, proc: subprocess.Popen) -> dict:
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, f"probe of {name} crashed:\n{stderr}"
    return json.loads(stdout.strip().splitlines()[-1])


PURE_MODULES = [m for floor in PURE for m in modules_of(floor)]


@pytest.fixture(scope="module")
def probes() -> dict[str, dict]:
    """Each pure module imported in its own fresh interpreter (two at a time)."""
    out, pending = {}, list(PURE_MODULES)
    while pending:
        batch, pending = pending[:2], pending[2:]
        procs = {m: _start_probe(f"fcp_gait_ros.{m}") for m in batch}
        out.update({m: _finish_probe(m, proc) for m, proc in procs.items()})
    return out


def test_every_sub_package_has_a_floor():
    floors = {m.split(".")[0] for m in modules() if "." in m}
    assert floors == set(LAYERS), f"sub-packages without an entry in LAYERS: {floors - set(LAYERS)}"
    top_level = [m for m in modules() if "." not in m and m not in LAYERS]
    assert top_level == [], f"modules outside every floor: {top_level}"


def test_the_probe_detects_hidden_imports(tmp_path):
    """The check can fail: a transitive PyBullet import (sim.run -> sim.physics) and an
    rclpy import hidden in try/except are both seen."""
    (tmp_path / "sneaky_core.py").write_text(
        "try:\n    import rclpy\nexcept ImportError:\n    rclpy = None\n")
    run = _start_probe("fcp_gait_ros.sim.run")
    sneaky = _start_probe("sneaky_core", (str(tmp_path),))
    run, sneaky = _finish_probe("sim.run", run), _finish_probe("sneaky_core", sneaky)
    assert any(a.startswith("pybullet") for a in run["attempts"]), run
    assert sneaky["attempts"] == ["rclpy"] and sneaky["error"] is None, sneaky


@pytest.mark.parametrize("module", PURE_MODULES)
def test_pure_module_loads_no_ros_physics_or_plotting(probes, module):
    probe = probes[module]
    floor = module.split(".")[0]
    assert probe["preloaded"] == [], f"{probe['preloaded']} already loaded at interpreter start"
    assert probe["attempts"] == [], f"fcp_gait_ros.{module} tried to import {probe['attempts']}"
    assert probe["error"] is None, f"fcp_gait_ros.{module} failed to import: {probe['error']}"
    assert probe["loaded"] == []
    allowed = LAYERS[floor] | {floor}
    outside = [m for m in probe["package"] if "." in m and m.split(".")[1] not in allowed]
    assert outside == [], f"fcp_gait_ros.{module} pulls in {outside}"


def test_layer_scan_finds_upward_and_lazy_imports(tmp_path, monkeypatch):
    fake = tmp_path / "fcp_gait_ros"
    (fake / "core").mkdir(parents=True)
    (fake / "sim").mkdir()
    for f in ("__init__.py", "core/__init__.py", "sim/__init__.py", "sim/physics.py"):
        (fake / f).write_text("")
    (fake / "core" / "bad.py").write_text(
        "from fcp_gait_ros.core import bad\n"
        "def f():\n    from fcp_gait_ros.sim import physics\n    import fcp_gait_ros.sim.physics\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    assert {v.split(" ")[0] for v in layer_violations("core.bad")} == {"core.bad:3", "core.bad:4"}


@pytest.mark.parametrize("module", modules())
def test_imports_point_down(module):
    """Also imports inside functions, which importing the module does not execute."""
    assert layer_violations(module) == []


@pytest.mark.parametrize("module", PURE_MODULES)
def test_pure_source_names_no_blocked_library(module):
    bad = [f"{module}:{line}: {name}" for name, line in _imports(ast.parse(_source(module).read_text()), module)
           if name.split(".")[0] in BLOCKED]
    assert bad == []


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports (a package's import means its __init__)."""
    known = set(modules())
    graph = {}
    for m in known:
        targets = set()
        for target, _ in project_imports(m):
            while target not in known and "." in target:
                target = target.rsplit(".", 1)[0]
            if target in known and target != m:
                targets.add(target)
        graph[m] = targets
    return graph


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles():
    # a package's __init__ importing its own modules is not a cycle of the layering
    graph = {m: {t for t in ts if not (m == t.rsplit(".", 1)[0] or t == m.rsplit(".", 1)[0])}
             for m, ts in import_graph().items()}
    assert _cycles(graph) == []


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


@pytest.mark.parametrize("module", PURE_MODULES)
def test_core_never_reads_a_clock(module):
    hits = clock_reads(_source(module))
    reason, allowed = CLOCK_ALLOWED.get(module, ("", set()))
    unexpected = [h for h in hits if h.split(": ", 1)[1] not in allowed]
    assert unexpected == [], f"fcp_gait_ros.{module} reads a clock; time enters the core as ticks"


def test_the_control_path_does_not_import_the_clock_allowed_modules(probes):
    """The allow-listed modules sit outside the control loop: none of the logic imports them."""
    for module in ("core.automaton", "core.controller", "core.lockstep", "core.operator_logic",
                   "harness.kinematic_plant", "core.metrics"):
        loaded = {m.removeprefix("fcp_gait_ros.") for m in probes[module]["package"]}
        assert not loaded & set(CLOCK_ALLOWED), (module, loaded & set(CLOCK_ALLOWED))


def _comment_lines(source: str) -> tuple[set[int], set[int]]:
    """(lines with a comment, lines that are only a comment) of ``source``."""
    with_comment, only_comment = set(), set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            with_comment.add(tok.start[0])
            if tok.line[:tok.start[1]].strip() == "":
                only_comment.add(tok.start[0])
    return with_comment, only_comment


def local_imports_without_reason(path: Path, root: Path = ROOT) -> list[str]:
    """``file:line: import`` of every import inside a function with no comment saying why.

    Imports that follow each other in a function are one block: a comment on the line(s)
    directly above the block (blank lines between allowed), or at the end of one of its
    import lines, covers that import and the ones after it in the block."""
    source = path.read_text()
    lines = source.splitlines()
    with_comment, only_comment = _comment_lines(source)
    out = set()
    for func in ast.walk(ast.parse(source)):
        if not isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(func):
            for field in ("body", "orelse", "finalbody"):
                body = getattr(node, field, None)
                if not isinstance(body, list):
                    continue
                covered = False
                for k, stmt in enumerate(body):
                    if not isinstance(stmt, (ast.Import, ast.ImportFrom)):
                        covered = False
                        continue
                    if k == 0 or not isinstance(body[k - 1], (ast.Import, ast.ImportFrom)):
                        above = stmt.lineno - 1          # the block starts: the nearest non-blank line above
                        while above >= 1 and not lines[above - 1].strip():
                            above -= 1
                        covered = above in only_comment
                    covered = covered or stmt.lineno in with_comment
                    if not covered:
                        out.add((stmt.lineno, f"{path.relative_to(root)}:{stmt.lineno}: "
                                              f"{lines[stmt.lineno - 1].strip()}"))
    return [text for _, text in sorted(out)]


def test_the_local_import_scan_finds_an_import_without_reason(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text(
        "def f():\n"
        "    # rclpy only for the node\n"
        "    import rclpy\n"
        "\n"
        "    from rclpy.node import Node\n"
        "    x = 1\n"
        "    import json\n"                              # line 7: no reason
        "    import pybullet as p  # only to load\n"
        "    import os\n"
        "    class C:\n"
        "        def g(self):\n"
        "            if x:\n"
        "                import sys\n"                   # line 13: no reason, nested
        "    return '# not a comment'; import re\n")     # line 14: '#' in a string only
    assert local_imports_without_reason(sample, tmp_path) == [
        "sample.py:7: import json", "sample.py:13: import sys", "sample.py:14: return '# not a comment'; import re"]


def test_function_local_imports_say_why():
    """Module-level imports by default; one inside a function only to keep a heavy optional
    dependency (rclpy, PyBullet, matplotlib, rosbags, ...) out of a module that is imported
    without it, with a comment saying so."""
    offenders = [o for p in sorted(PACKAGE.rglob("*.py")) if "__pycache__" not in p.parts
                 for o in local_imports_without_reason(p)]
    assert offenders == [], ("function-local imports without a reason comment (hoist them, or say why "
                             "on the line above):\n" + "\n".join(offenders))
