"""The launcher's warm spare: a leg process started ahead, so that a leg node that dies
is back in the lockstep quickly (docs/graph.md, "Failure model").

A fresh leg process spends seconds before it announces itself (measured on 2 busy cores:
3 to 5 s from the restart to its announcement on /fcp/ready): the interpreter, the
imports (rclpy, numpy, the project), the rclpy context and a DDS participant that every
other participant must discover.  The spare (``fcp-leg --spare``, ros/leg_node.py) has
done all of that while the run goes on and waits on its stdin.  When a leg process dies
and is to be restarted (launch/faults.py Respawner decides that, as before), the launcher
writes the spare one line (ros/spare.py): the leg's own arguments -- exactly those of a
fresh start of that leg (its names, the run's scenario, the ROS arguments) -- and the
leg's log.  The spare creates the same LegNode a fresh process would, so the rejoin
(its planned tick, the rebuilt automaton) and the trajectory are those of a cold restart.

The decisions live here, in :class:`WarmSpare`: hand a leg to the spare only if it is
alive and was started with the leg's interpreter, module and ROS arguments (else the
leg is restarted afresh, as without a spare); start the next spare once the leg it
became has announced itself (its imports would compete for the CPU with the rejoin), or
:data:`REPLACE_AFTER_S` after the hand-over at the latest; a spare that dies while
waiting is noted and started again (up to :data:`MAX_SPARE_DEATHS` times, then restarts
are cold) without ending the run.  The spare is a child like the others: stopped with
them at the end, by its process group.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from fcp_gait_ros.launch.supervisor import Child, Children, describe_exit
from fcp_gait_ros.ros.common import split_ros_args
from fcp_gait_ros.ros.spare import encode_handoff

__all__ = ["WarmSpare", "LEG_MODULE", "SPARE_ROLE", "module_arguments", "leg_arguments", "spare_argv", "compatible",
           "REPLACE_AFTER_S", "MAX_SPARE_DEATHS"]

LEG_MODULE = "fcp_gait_ros.ros.leg_node"
SPARE_ROLE = "spare"
#: The next spare starts at the latest this long after a hand-over [s, wall] (normally
#: as soon as the leg it became has announced itself).
REPLACE_AFTER_S = 10.0
#: A spare that dies while it waits is started again at most this many times in a run.
MAX_SPARE_DEATHS = 3


def _module_at(argv: Sequence[str]) -> int | None:
    """Index of the module name after ``-m`` in an interpreter command line, or None."""
    argv = list(argv)
    for i, a in enumerate(argv[:-1]):
        if a == "-m":
            return i + 1
    return None


def module_arguments(argv: Sequence[str]) -> tuple[str, list[str]] | None:
    """The module after ``-m`` in an interpreter command line and the arguments after
    it, or None if it has no ``-m MODULE``."""
    i = _module_at(argv)
    if i is None:
        return None
    return str(argv[i]), [str(a) for a in argv[i + 1:]]


def leg_arguments(argv: Sequence[str]) -> list[str] | None:
    """The arguments of a leg process's command line after ``-m fcp_gait_ros.ros.leg_node``
    (what a spare is handed), or None if it is not a leg process's."""
    found = module_arguments(argv)
    if found is None or found[0] != LEG_MODULE:
        return None
    return found[1]


def spare_argv(leg_argv: Sequence[str]) -> list[str]:
    """The command line of a spare for legs started as ``leg_argv``: the same interpreter
    and module, ``--spare`` and the same ROS arguments (its context is made with them)."""
    args = leg_arguments(leg_argv)
    if args is None:
        raise ValueError(f"not a leg process's command line: {' '.join(map(str, leg_argv))}")
    i = _module_at(leg_argv)
    return [str(a) for a in leg_argv[:i + 1]] + ["--spare"] + split_ros_args(args)[1]


def compatible(spare: Sequence[str], leg_argv: Sequence[str]) -> bool:
    """Can the spare started as ``spare`` become the legs of ``leg_argv``?  Same
    interpreter, flags and module, and the same ROS arguments."""
    args = leg_arguments(leg_argv)
    if args is None:
        return False
    try:
        return list(map(str, spare)) == spare_argv(leg_argv)
    except ValueError:
        return False


class WarmSpare:
    """One spare leg process kept ready (module docstring).  ``argv``: the spare's command
    line (:func:`spare_argv`); ``say``: one line of output; ``clock``: the wall clock."""

    def __init__(self, children: Children, argv: Sequence[str], say: Callable[[str], None],
                 clock: Callable[[], float] = time.monotonic):
        self.children, self.argv, self.say, self.clock = children, [str(a) for a in argv], say, clock
        self.current: Child | None = None
        self.started = 0                   # spares started in this run
        self.deaths = 0                    # spares that died while waiting
        self.used = 0                      # hand-overs
        self._replace: tuple[int, float] | None = None   # (pid of the leg it became, latest start)

    def start(self, fork: Callable | None = None) -> Child:
        """Start a spare: with its own interpreter, or ``fork(log_path)`` (the fork server's
        process with a stdin pipe, Children.start_forked; the first spare of a run)."""
        self.started += 1
        name = f"spare-{self.started}"
        if fork is not None:
            self.current = self.children.start_forked(name, "the warm spare", self.argv, fork, role=SPARE_ROLE)
        else:
            self.current = self.children.start(name, "the warm spare", self.argv, role=SPARE_ROLE, stdin_pipe=True)
        return self.current

    def take(self, child: Child, note: str = "") -> bool:
        """Hand the exited leg process ``child`` to the spare (it becomes that process:
        Children.adopt); False if there is no live, compatible spare (restart it afresh)."""
        spare = self.current
        if spare is None or spare.poll() is not None or not compatible(spare.argv, child.argv):
            return False
        line = encode_handoff(leg_arguments(child.argv), child.log_path.resolve())
        if not self.children.adopt(child, spare, line, note):
            return False                   # it died just now: Children.dead() reports it
        self.current = None
        self.used += 1
        self._replace = (child.pid, self.clock() + REPLACE_AFTER_S)
        return True

    def poll(self, announced: Callable[[int], bool]) -> Child | None:
        """Start the next spare when it is due (``announced(pid)``: that process has
        announced itself on /fcp/ready); returns it, if one was started."""
        if self._replace is None or self.current is not None:
            return None
        pid, latest = self._replace
        if not announced(pid) and self.clock() < latest:
            return None
        self._replace = None
        spare = self.start()
        self.say(f"started the next warm spare (pid {spare.pid}; log {spare.log_path})")
        return spare

    def died(self, spare: Child) -> Child | None:
        """A spare exited while waiting: noted, and another started (at most
        MAX_SPARE_DEATHS times); the run goes on.  Returns the new spare, if any."""
        self.children.forget(spare)
        if spare is self.current:
            self.current = None
        self.deaths += 1
        what = f"the warm spare (pid {spare.pid}) exited with {describe_exit(spare.poll())} (log {spare.log_path})"
        if self.deaths > MAX_SPARE_DEATHS:
            self.say(f"{what}; no more spares ({MAX_SPARE_DEATHS} died): a leg that dies is restarted afresh")
            return None
        new = self.start()
        self.say(f"{what}; started another (pid {new.pid})")
        return new

    @property
    def report(self) -> dict:
        """For the summary: spares started, hand-overs, spares that died."""
        return {"started": self.started, "used": self.used, "died": self.deaths}
