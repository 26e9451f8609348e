"""Test isolation for every ROS test of this project (see test/rosproc.py).

On import, before any test module can import rclpy, this file gives the session its own
``ROS_DOMAIN_ID`` (1..100, unique among concurrent test sessions on the machine) and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in ``os.environ``, so the test process and
every subprocess it starts see only each other.

Fixtures:
  ``ros_env``       the isolated environment (a dict) for subprocesses started by hand.
  ``procs``         a :class:`rosproc.ProcessManager`: ``procs.start_python(script, *args,
                    timeout=...)`` / ``start_module`` start Python programs in their own
                    process group; at the end of the test all of them are stopped by PID
                    (SIGINT, SIGTERM, SIGKILL); a failing test gets their output in its report.
  ``mprocs``        the same, shared by the tests of one module (a run made once per module
                    by a module-scoped fixture); stopped when the module ends.
  ``rclpy_context`` an initialised ``rclpy.Context`` of the test process, shut down after.

Marker ``ros``: the test needs ROS 2 (rclpy, DDS discovery).  At the end of the session,
any started process (or a member of its process group, or any child of the test process)
still alive makes the run fail.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rosproc  # noqa: E402

rosproc.isolate_environment()

_LEFTOVER_ERRORS: list[str] = []


def pytest_report_header(config):
    return (f"ROS isolation: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")


@pytest.fixture(scope="session")
def ros_env() -> dict[str, str]:
    """The isolated environment of this session, for subprocesses."""
    return dict(rosproc.isolate_environment(dict(os.environ)))


@pytest.fixture
def procs(request, ros_env, tmp_path):
    """Start subprocesses for this test; all are stopped by PID when it ends."""
    manager = rosproc.ProcessManager(ros_env, tmp_path / "procs", owner=request.node.nodeid)
    request.node._fcp_procs = manager
    yield manager
    manager.stop_all()


@pytest.fixture(scope="module")
def mprocs(request, ros_env, tmp_path_factory):
    """Subprocesses shared by the tests of one module; all stopped by PID when it ends."""
    manager = rosproc.ProcessManager(ros_env, tmp_path_factory.mktemp("procs"),
                                     owner=request.module.__name__)
    yield manager
    manager.stop_all()


@pytest.fixture
def rclpy_context():
    """An initialised rclpy context of the test process (isolated like the subprocesses)."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    manager = getattr(item, "_fcp_procs", None)
    if manager is None or not manager.processes or report.passed or report.skipped:
        return
    # Stop them now so their output is complete, then attach it to the failing report.
    manager.stop_all()
    for title, text in manager.report():
        report.sections.append((title, text))


def pytest_sessionfinish(session, exitstatus):
    problems = [f"started by the tests and still alive: {d}" for d in rosproc.leftovers()]
    strays = []
    try:
        import psutil
        for child in psutil.Process().children(recursive=True):
            try:
                if child.status() != psutil.STATUS_ZOMBIE:
                    problems.append(f"child process of the test session still alive: pid "
                                    f"{child.pid} {' '.join(child.cmdline())}")
                    strays.append(child)
            except psutil.NoSuchProcess:
                pass
    except ImportError:
        pass
    if problems:
        rosproc.kill_leftovers()
        for child in strays:
            try:
                child.kill()
                child.wait(5)
            except Exception:
                pass
        _LEFTOVER_ERRORS.extend(problems)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter):
    if _LEFTOVER_ERRORS:
        terminalreporter.section("leftover processes (the run FAILS)", red=True)
        for line in _LEFTOVER_ERRORS:
            terminalreporter.line(line, red=True)
        terminalreporter.line("they have been killed now; a test must stop what it starts "
                              "(use the `procs` fixture)", red=True)
