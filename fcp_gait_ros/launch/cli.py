"""``fcp-launch``: run a scenario with the node graph, all started by one Python script.

    fcp-launch [--layout processes|groups:K|single-process|direct] [--scenario NAME|FILE]
               [--duration S] [--realtime] [--summary FILE.json] [--run-dir DIR]
               [--gui] [--seed N] [--params FILE ...] [--param key:=value ...]
               [--domain-id ID] [--shared-domain] [--network] [--only ROLE[,ROLE]] [--record FILE.mcap]
               [--foxglove [PORT]] [--animation [FPS]] [--snapshot-times T,T,...]
               [--disable-leg L5[,R8]] [--no-respawn] [--max-restarts N] [--no-spare]
               [--no-forkserver]
               [--quiet] [--ros-args -p key:=value ...]

Layouts (docs/graph.md): ``processes`` (default) one OS process per node: the
simulator, the operator and the 2N leg nodes; ``groups:K`` the same, but K leg nodes per
process (consecutive in leg order: ``groups:2`` is one process per segment), under one
EventsExecutor each; ``single-process`` every node in this process under one
EventsExecutor; ``direct`` no ROS at all (DirectLoop).  They give the same
``trajectory_sha256`` for the same scenario and parameters.

``--foxglove [PORT]`` serves the running graph's viewer topics (TF, the URDF, markers, ...)
over the Foxglove WebSocket protocol on ws://localhost:PORT (default 8765; all interfaces
with ``--network``); ``--animation [FPS]`` has the simulator render frames of a moving
picture (default 5 per sim second) into RUN_DIR/animation.npz, which ``fcp-report RUN_DIR
--animation`` encodes (docs/visualisation.md).

Faults (docs/graph.md, "Failure model"): a scenario's ``faults`` entries are injected at
their ticks in every layout (processes: the launcher kills or stops the process; direct:
the loop does the same to its controllers); ``--disable-leg L5`` loses a leg from the
start (it is never started).  In the processes layout a leg node, the operator or the
recorder that exits while the run goes on is restarted (``--no-respawn``: the run fails
instead; ``--max-restarts``, default 3 per node); a dead simulator ends the run (exit 1).
With respawn the launcher keeps a warm spare leg process (launch/spare.py: started and
initialised ahead, it becomes the restarted leg, so that the leg is back within about a
second instead of a fresh process's several; ``--no-spare``: restart legs afresh).
The simulator, the leg processes, the operator and the first warm spare are forked from
one fork server that has imported what they need (launch/forkserver.py;
``--no-forkserver``: each starts its own interpreter).
Every DDS participant of the run uses UDP only, never shared memory, and without
``--network`` the loopback interface only (launch/faults.py).  A ROS run refuses to start
(exit 1, naming the nodes) while another fcp run's nodes are on its ROS domain: two runs
on one domain would read each other's messages (``--shared-domain`` starts anyway;
``--only`` runs, spread over hosts, are not checked).

Everything is validated before anything starts (exit 2 with one line naming the
problem).  The run folder (default ``runs/<scenario>-<timestamp>/``) receives each
node's log (``logs/``), ``summary.json`` and ``history.npz``.  Exit codes: 0 the run
completed; 1 it failed (a node died, the graph did not come up...); 2 bad options,
parameters or scenario; 130 stopped with Ctrl-C.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from collections import Counter
from functools import partial
from pathlib import Path

import yaml

from fcp_gait_ros.core.config import ConfigError, default_config_path, load_config
from fcp_gait_ros.core.faults import FaultPlan
from fcp_gait_ros.core.lockstep import leg_ids, schedule_ticks
from fcp_gait_ros.core.options import OptionError, parse_param_overrides, parse_times, resolve_scenario, ticks_for
from fcp_gait_ros.core.scenario import FaultEntry, ScenarioError
from fcp_gait_ros.launch.faults import FaultInjector, Respawner, transport_env
from fcp_gait_ros.launch.forkserver import FORKSERVER_MODULE, ForkServer, ForkServerError
from fcp_gait_ros.launch.spare import LEG_MODULE, SPARE_ROLE, WarmSpare, module_arguments, spare_argv
from fcp_gait_ros.launch.supervisor import Children, Supervisor, describe_exit, tail
from fcp_gait_ros.ros.common import StopFlag, die_with_parent, init_context, make_executor
from fcp_gait_ros.ros.topics import graph_spec, leg_fqn, parse_leg_name
from fcp_gait_ros.sim.model import check_segments

__all__ = ["main", "build_parser"]

PROG = "fcp-launch"
LAYOUTS = ("processes", "single-process", "direct")        # and groups:K (layout_type)
ROLES = ("sim", "operator", "legs")
#: The simulator's and the operator's node modules (python -m).
SIM_MODULE, OPERATOR_MODULE = "fcp_gait_ros.ros.sim_node", "fcp_gait_ros.ros.operator_node"
EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: defaults of --foxglove and --animation (launch/foxglove.py DEFAULT_PORT, sim/animation.py
#: DEFAULT_FPS; not imported here: the parser must not load foxglove or pybullet)
FOXGLOVE_PORT, ANIMATION_FPS = 8765, 5.0


class _UsageError(Exception):
    pass


class _LineStream:
    """A stream that ends progress lines with newlines (for logs and pipes)."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text: str) -> None:
        self.stream.write(text.replace("\r", "\n"))

    def flush(self) -> None:
        self.stream.flush()

    def isatty(self) -> bool:
        return False


def layout_type(text: str) -> str:
    """argparse type of --layout: one of LAYOUTS or ``groups:K`` (K >= 1 leg nodes per process)."""
    if text in LAYOUTS:
        return text
    k = group_size(text)
    if k is None:
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(LAYOUTS)}, groups:K)")
    return f"groups:{k}"


def group_size(layout: str) -> int | None:
    """K of a ``groups:K`` layout (None for the other layouts or a bad K)."""
    if not layout.startswith("groups:"):
        return None
    try:
        k = int(layout[len("groups:"):])
    except ValueError:
        return None
    return k if k >= 1 else None


def default_run_dir(scenario_name: str, root: str | Path = "runs") -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{scenario_name}-{stamp}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = Path(f"{base}-{n}")
    return path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description="Run the FCP centipede: simulator, operator and one node per leg.",
        epilog="Arguments after --ros-args: '-p key:=value' (same as --param) and "
               "'--params-file FILE' (same as --params).")
    p.add_argument("--layout", type=layout_type, default="processes", metavar="LAYOUT",
                   help="processes: one OS process per node (default); groups:K: K leg nodes per process; "
                        "single-process: all nodes in this process, one EventsExecutor; direct: no ROS")
    p.add_argument("--scenario", default="flat", help="scenario name (config/scenarios) or file (default: flat)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="sim seconds to run (default: the scenario's duration_s)")
    p.add_argument("--realtime", action="store_true", help="never faster than the wall clock (for live teleop)")
    p.add_argument("--summary", type=Path, default=None, metavar="FILE.json", help="also write the summary here")
    p.add_argument("--run-dir", type=Path, default=None, metavar="DIR",
                   help="run folder (default runs/<scenario>-<timestamp>)")
    p.add_argument("--gui", action="store_true", help="PyBullet GUI (needs a display)")
    p.add_argument("--seed", type=int, default=None, help="seed of a heightfield scenario")
    p.add_argument("--perturb-seed", type=int, default=None, metavar="S",
                   help="perturb the initial state reproducibly with seed S (0: the nominal start); "
                        "the same as --param sim.perturbation.seed:=S")
    p.add_argument("--params", action="append", default=[], metavar="FILE",
                   help="parameter file laid over config/fcp_gait.yaml (repeatable, later wins)")
    p.add_argument("--param", action="append", default=[], metavar="KEY:=VALUE",
                   help="one parameter override, e.g. gait.kp:=500.0 (repeatable)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: the environment's, or 0)")
    p.add_argument("--network", action="store_true",
                   help="discover nodes on the network (multi-host); default: this host only")
    p.add_argument("--no-forkserver", action="store_true",
                   help="processes/groups layouts: start every node process with its own interpreter "
                        "(by default they are forked from one that has imported what they need)")
    p.add_argument("--shared-domain", action="store_true",
                   help="start even if another fcp run's nodes are on this ROS domain (by default the "
                        "launcher refuses: two runs on one domain read each other's messages)")
    p.add_argument("--only", default=None, metavar="ROLE[,ROLE]",
                   help="start only these (processes layout): sim, operator, legs, or leg names such as L3")
    p.add_argument("--record", type=Path, default=None, metavar="FILE.mcap",
                   help="record every topic into a ros2 MCAP bag (fcp-bag record)")
    p.add_argument("--startup-timeout", type=float, default=120.0, metavar="S",
                   help="wall seconds for the graph to come up (default 120)")
    p.add_argument("--quiet", action="store_true", help="no progress, only errors and the final line")
    p.add_argument("--snapshot-times", type=parse_times, default=None, metavar="T,T,...",
                   help="the simulator renders the world at these sim times [s] into "
                        "RUN_DIR/snapshots.npz (fcp-report RUN_DIR makes snapshots.png of them)")
    p.add_argument("--foxglove", nargs="?", type=int, const=FOXGLOVE_PORT, default=None, metavar="PORT",
                   help=f"serve the graph's topics live to Foxglove over WebSocket on PORT (default "
                        f"{FOXGLOVE_PORT}; 0: a free port), on localhost unless --network (ROS layouts)")
    p.add_argument("--animation", nargs="?", type=float, const=ANIMATION_FPS, default=None, metavar="FPS",
                   help=f"the simulator renders a moving picture of the run, FPS frames per sim second "
                        f"(default {ANIMATION_FPS:g}), into RUN_DIR/animation.npz (fcp-report RUN_DIR "
                        "--animation makes animation.gif of it)")
    p.add_argument("--disable-leg", action="append", default=[], metavar="LEG[,LEG]",
                   help="lose these legs for good from the start (e.g. L5): lifted and held clear, their "
                        "neighbours relay around them (repeatable)")
    p.add_argument("--no-respawn", action="store_true",
                   help="processes layout: a node that exits ends the run instead of being restarted")
    p.add_argument("--max-restarts", type=int, default=3, metavar="N",
                   help="processes layout: restart a node at most N times (default 3)")
    p.add_argument("--no-spare", action="store_true",
                   help="processes layout: no warm spare; by default, with respawn, one more leg process "
                        "is started ahead (imports, ROS and DDS done) and waits to become a leg that dies, "
                        "which is then back in the lockstep sooner than a fresh process")
    p.add_argument("--tick-times", type=Path, default=None, metavar="FILE.npz",
                   help="benchmark instrumentation (fcp-bench): when the simulator published each leg's "
                        "state and received its command, per tick")
    return p


def _split_ros_args(argv: list[str]) -> tuple[list[str], list[str], list[str]]:
    """(own args, -p overrides, params files) from a command line with --ros-args."""
    if "--ros-args" not in argv:
        return argv, [], []
    i = argv.index("--ros-args")
    own, rest = argv[:i], argv[i + 1:]
    if "--" in rest:
        j = rest.index("--")
        own += rest[j + 1:]
        rest = rest[:j]
    overrides, files = [], []
    k = 0
    while k < len(rest):
        a = rest[k]
        if a in ("-p", "--param") and k + 1 < len(rest):
            overrides.append(rest[k + 1])
            k += 2
        elif a == "--params-file" and k + 1 < len(rest):
            files.append(rest[k + 1])
            k += 2
        elif a.startswith("--") and a not in ("--remap", "-r", "--log-level", "--enclave"):
            # an fcp-launch option after the ROS arguments: the ROS section ends here
            own += rest[k:]
            break
        else:
            raise _UsageError(f"unsupported ROS argument {a!r} (supported: -p key:=value, --params-file FILE)")
    return own, overrides, files


def _parse_only(text: str | None, segments: int):
    """--only -> (sim?, operator?, set of (segment, side)) or None for everything."""
    if text is None:
        return None
    sim = op = False
    legs = set()
    for part in [p.strip() for p in text.split(",") if p.strip()]:
        if part == "sim":
            sim = True
        elif part == "operator":
            op = True
        elif part == "legs":
            legs.update(leg_ids(segments))
        else:
            try:
                legs.add(parse_leg_name(part, segments))
            except ValueError as exc:
                raise _UsageError(f"--only: {exc}; roles are sim, operator, legs or leg names") from None
    if not (sim or op or legs):
        raise _UsageError("--only: nothing to start")
    return sim, op, legs


def _ros_param_args(config_file: Path, overlays: list[str], overrides: list[str]) -> list[str]:
    args = ["--params-file", str(config_file)]
    for f in overlays:
        args += ["--params-file", str(f)]
    for o in overrides:
        args += ["-p", o]
    return args


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    err = sys.stderr
    die_with_parent()          # started by a campaign (FCP_PARENT_PID): SIGTERM, i.e. stop, when it dies
    try:
        own, ros_overrides, ros_files = _split_ros_args(argv)
    except _UsageError as exc:
        print(f"{PROG}: error: {exc}", file=err)
        return EXIT_USAGE
    args = build_parser().parse_args(own)
    overlays = list(args.params) + ros_files
    overrides_text = list(args.param) + ros_overrides
    if args.perturb_seed is not None:
        overrides_text.append(f"sim.perturbation.seed:={args.perturb_seed}")

    # ---------------------------------------------------------------- validate everything first
    try:
        overrides = parse_param_overrides(overrides_text)
        for f in overlays:
            if not Path(f).is_file():
                raise OptionError(f"--params {f}: no such parameter file")
        cfg = load_config(None, overrides=overrides, overlays=overlays)
        check_segments(cfg)                       # PyBullet's link limit, before anything starts
        scenario = resolve_scenario(args.scenario, args.seed)
        duration = args.duration if args.duration is not None else scenario.duration_s
        ticks = ticks_for(duration, cfg.sim.control_dt_s)
        only = _parse_only(args.only, cfg.robot.segments)
        if only is not None and args.layout != "processes":
            raise OptionError("--only needs --layout processes")
        k = group_size(args.layout)
        if k is not None and k > 2 * cfg.robot.segments:
            raise OptionError(f"--layout {args.layout}: K must be at most the {2 * cfg.robot.segments} legs")
        if args.record is not None and args.layout == "direct":
            raise OptionError("--record needs a ROS layout (processes or single-process)")
        if args.foxglove is not None:
            if args.layout == "direct":
                raise OptionError("--foxglove needs a ROS layout (processes or single-process): "
                                  "the direct layout has no topics")
            if not 0 <= args.foxglove <= 65535:
                raise OptionError(f"--foxglove: port must be in 0..65535, got {args.foxglove}")
        if args.animation is not None and not 0 < args.animation <= 1.0 / cfg.sim.control_dt_s:
            raise OptionError(f"--animation: frames per second must be in (0, {1.0 / cfg.sim.control_dt_s:g}] "
                              f"(one per control tick at most), got {args.animation:g}")
        if args.domain_id is not None and not 0 <= args.domain_id <= 232:
            raise OptionError(f"--domain-id must be in 0..232, got {args.domain_id}")
        if args.startup_timeout <= 0:
            raise OptionError("--startup-timeout must be > 0")
        if args.max_restarts < 0:
            raise OptionError("--max-restarts must be >= 0")
        disabled = [d.strip() for item in args.disable_leg for d in item.split(",") if d.strip()]
        plan = FaultPlan.from_scenario(cfg, scenario, disabled)
        if (args.layout == "single-process" or k is not None) and any(
                o.kind in ("kill", "stop") or (o.for_good and o.start > 0) for o in plan.outages):
            raise OptionError(f"{scenario.source}: faults: kill and stop entries need --layout processes "
                              f"(or direct): the {args.layout} layout cannot kill one of its nodes alone")
        if only is not None and plan:
            raise OptionError("--only: a run with faults (scenario faults, --disable-leg) runs on one host")
    except (ConfigError, ScenarioError, OptionError, _UsageError) as exc:
        print(f"{PROG}: error: {exc}", file=err)
        return EXIT_USAGE
    run_dir = args.run_dir if args.run_dir is not None else default_run_dir(scenario.name)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"{PROG}: error: cannot create the run folder {run_dir}: {exc.strerror}", file=err)
        return EXIT_USAGE
    if disabled:
        scenario = _with_disabled_legs(scenario, disabled, run_dir)

    stop = StopFlag().install()
    out = err if err.isatty() else _LineStream(err)
    if not args.quiet:
        print(f"{PROG}: scenario '{scenario.name}' ({ticks * cfg.sim.control_dt_s:.2f} s sim), layout "
              f"{args.layout}, {cfg.robot.segments} segments; run folder {run_dir}", file=err, flush=True)

    if args.layout == "direct":
        # PyBullet (sim.run) only for the direct layout: the parser and the ROS launcher run without it
        from fcp_gait_ros.launch.direct import run_direct
        summary = run_direct(cfg, scenario, ticks, run_dir=run_dir, summary_path=args.summary,
                             progress=not args.quiet, realtime=args.realtime, gui=args.gui, stop=stop,
                             stream=out, tick_times=args.tick_times, snapshot_times=args.snapshot_times,
                             animation_fps=args.animation, plan=plan)
        _final_line(summary, run_dir, err)
        return EXIT_INTERRUPTED if summary.get("interrupted") else EXIT_OK

    # ---------------------------------------------------------------- ROS environment
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    # the discovery range and the loopback profile, before any participant exists
    os.environ.update(transport_env(run_dir, args.network))
    if not args.network:
        os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.setdefault("ROS_LOG_DIR", str(run_dir / "logs" / "ros"))
    param_args = _ros_param_args(default_config_path(), overlays, overrides_text)
    ticks_of = schedule_ticks([(c.t, c.value) for c in scenario.commands], cfg.sim.control_dt_s)
    schedule = [(tick, c.label) for (tick, _), c in zip(ticks_of, scenario.commands)]
    run = _Run(args, cfg, scenario, ticks, run_dir, param_args, schedule, only, stop, out, plan)
    try:
        return run.execute()
    finally:
        run.cleanup()


def _with_disabled_legs(scenario, legs: list[str], run_dir: Path):
    """The scenario with a ``{t: 0, fault: kill, node: LEG, respawn: false}`` entry per
    disabled leg, written as the run's scenario file (``RUN_DIR/scenario.yaml``), which
    every node reads: one source for the plan everywhere (the bag's metadata included)."""
    # rosbags and mcap (bag.runmeta) only when legs are disabled: a plain run does not load them
    from fcp_gait_ros.bag.runmeta import scenario_to_dict
    faults = tuple(FaultEntry(t=0.0, fault="kill", node=leg, respawn=False) for leg in legs) + tuple(scenario.faults)
    derived = dataclasses.replace(scenario, faults=faults, source=str(run_dir / "scenario.yaml"))
    text = (f"# {scenario.source} with --disable-leg {','.join(legs)} (written by fcp-launch)\n"
            + yaml.safe_dump(scenario_to_dict(derived), sort_keys=False))
    Path(derived.source).write_text(text)
    return derived


def _final_line(summary: dict | None, run_dir: Path, err) -> None:
    if not summary:
        return
    print(f"{PROG}: {'interrupted' if summary.get('interrupted') else 'finished'}: {summary['scenario']} "
          f"({summary['layout']}): {summary['sim_time_s']:.2f} s sim in {summary['wall_time_s']:.2f} s wall "
          f"(RTF {summary['rtf']}), forward {summary['forward_m']:+.3f} m, heading "
          f"{summary['heading_change_deg']:+.1f} deg, fallen {summary['fallen']}, deadline misses "
          f"{summary['deadline_misses']}; trajectory {summary['trajectory_sha256'][:16]}; "
          f"summary {run_dir / 'summary.json'}", file=err, flush=True)


class _Run:
    """One ROS run (processes or single-process layout)."""

    def __init__(self, args, cfg, scenario, ticks, run_dir: Path, param_args, schedule, only, stop, out, plan):
        self.args, self.cfg, self.scenario, self.ticks = args, cfg, scenario, ticks
        self.plan = plan
        self.respawner = Respawner(not args.no_respawn, args.max_restarts)
        self.injector = None
        self.spare: WarmSpare | None = None
        self.server: ForkServer | None = None    # while it serves the nodes' first starts
        self.forked: Counter = Counter()          # processes it forked, by role
        self.restarts: list[dict] = []
        self.cut_bags: list[Path] = []
        self.run_dir, self.param_args, self.schedule, self.only = run_dir, param_args, schedule, only
        self.stop, self.out, self.err = stop, out, sys.stderr
        self.children = None
        self.context = None
        self.nodes: list = []
        self.sup = None
        self.sim_node = None
        self.executor = None
        self.foxglove = None

    def say(self, text: str) -> None:
        if not self.args.quiet:
            print(f"{PROG}: {text}", file=self.err, flush=True)

    def error(self, text: str) -> None:
        print(f"{PROG}: error: {text}", file=self.err, flush=True)

    # ---------------------------------------------------------------- what runs where
    def _local_roles(self):
        legs = [leg for leg in leg_ids(self.cfg.robot.segments) if not self._lost_from_start(*leg)]
        if self.only is None:
            return True, True, legs
        sim, op, only_legs = self.only
        return sim, op, [leg for leg in legs if leg in only_legs]

    def _lost_from_start(self, segment, side) -> bool:
        o = self.plan.leg_outage(segment, side, 0)
        return o is not None and o.for_good

    def _leg_args(self) -> list[str]:
        return ["--scenario", str(self.scenario.source)] if self.plan else []

    def _sim_args(self, layout: str) -> list[str]:
        a = self.args
        out = ["--scenario", self.scenario.source, "--duration", repr(self.ticks * self.cfg.sim.control_dt_s),
               "--run-dir", str(self.run_dir), "--layout", layout]
        if a.realtime:
            out.append("--realtime")
        if a.seed is not None:
            out += ["--seed", str(a.seed)]
        if a.gui:
            out.append("--gui")
        if a.tick_times is not None:
            out += ["--tick-times", str(a.tick_times)]
        if a.snapshot_times:
            out += ["--snapshot-times", ",".join(repr(t) for t in a.snapshot_times)]
        if a.animation is not None:
            out += ["--animation", repr(a.animation)]
        return out

    def _spare_wanted(self, legs_local) -> bool:
        """A warm spare: legs in this launcher's processes, respawn and no --no-spare."""
        return bool(legs_local) and not self.args.no_respawn and not self.args.no_spare

    def _start(self, name: str, node: str, argv: list, role: str) -> None:
        """Start a node process: forked by the fork server while it serves, else (also once
        it has failed: said once) with its own interpreter."""
        if self.server is not None:
            try:
                self.children.start_forked(name, node, argv, partial(self.server.fork, *module_arguments(argv)),
                                           role=role)
                self.forked[role] += 1
                return
            except ForkServerError as exc:
                self.say(f"{exc}; the remaining nodes start with their own interpreters")
                self.server = None
        self.children.start(name, node, argv, role=role)

    def _start_spare(self) -> None:
        """The run's first warm spare, forked by the fork server if it serves (said and
        started afresh if that fails)."""
        if self.server is not None:
            try:
                self.spare.start(partial(self.server.fork, *module_arguments(self.spare.argv), stdin=True))
                self.forked[SPARE_ROLE] += 1
                return
            except ForkServerError as exc:
                self.say(f"{exc}; the warm spare starts with its own interpreter")
                self.server = None
        self.spare.start()

    def _forked_line(self) -> str | None:
        """What the fork server forked, for the start-up output (None: nothing)."""
        f = self.forked
        which = (["the simulator"] if f["sim"] else []) + ([f"{f['leg']} of the leg processes"] if f["leg"] else []) \
            + (["the operator"] if f["operator"] else []) + (["the warm spare"] if f[SPARE_ROLE] else [])
        if not which:
            return None
        listed = which[0] if len(which) == 1 else f"{', '.join(which[:-1])} and {which[-1]}"
        return f"{listed} forked by the fork server (launch/forkserver.py)"

    def _fork_server(self, children: Children, spare: bool) -> ForkServer | None:
        """The fork server of the simulator, the legs, the operator and the first warm spare
        (launch/forkserver.py; ``spare``: with a stdin pipe for it), or None (said why)
        if it cannot start."""
        try:
            return ForkServer([sys.executable, "-u", "-m", FORKSERVER_MODULE], children.env,
                              children.log_dir / "forkserver.log", stdin_pipe=spare)
        except (ForkServerError, OSError) as exc:
            self.say(f"no fork server ({exc}): every node starts with its own interpreter")
            return None

    def _other_run_nodes(self) -> str | None:
        """Why this run must not start on its ROS domain (another run's nodes are on it),
        or None.  Not with --only: a run spread over hosts has its other nodes there."""
        # rclpy (ros.graph_check) only in a ROS layout
        from fcp_gait_ros.ros.graph_check import run_nodes_on_domain
        seen = run_nodes_on_domain(self.context)
        if not seen:
            return None
        domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        shown = ", ".join(seen[:4]) + (f" and {len(seen) - 4} more" if len(seen) > 4 else "")
        return (f"ROS_DOMAIN_ID {domain} already has nodes of another fcp run ({shown}): two runs on one "
                f"domain read each other's messages. Stop that run, or start this one on another domain "
                f"(--domain-id {(domain + 1) % 233}); --shared-domain starts anyway")

    def _record_meta(self, layout: str, cli: bool):
        """The bag's run metadata (full parameters, resolved scenario, ticks) and, at its
        close, the run summary, so that ``fcp-bag resim`` can re-run it (bag/runmeta.py)."""
        # rosbags and mcap (bag.runmeta) only with --record
        from fcp_gait_ros.bag import runmeta
        make = runmeta.recorder_cli_args if cli else runmeta.recorder_kwargs
        return make(self.cfg, self.scenario, self.ticks, seed=self.args.seed, layout=layout,
                    summary_file=self.run_dir / "summary.json")

    def execute(self) -> int:
        a = self.args
        sim_local, op_local, legs_local = self._local_roles()
        lost = {leg_fqn(seg, side) for seg, side in
                [(o.leg[0], o.leg[1]) for o in self.plan.outages if o.leg and o.start == 0 and o.for_good]}
        expected = [name for name in graph_spec(self.cfg.robot.segments) if name not in lost]
        py = sys.executable
        t0 = time.monotonic()
        self.context = init_context([PROG])
        recorder_name = None
        if a.layout == "processes" or group_size(a.layout) is not None:
            self.children = ch = Children(self.run_dir / "logs", dict(os.environ))
            # it imports while the domain is looked at: no participant of it exists before a fork
            if (sim_local or legs_local or op_local) and not a.no_forkserver:
                self.server = self._fork_server(ch, self._spare_wanted(legs_local))
        if self.only is None and not a.shared_domain:
            busy = self._other_run_nodes()
            if busy:
                if self.server is not None:
                    self.server.close()
                self.error(busy)
                return EXIT_FAIL
        if self.children is not None:
            ch = self.children
            if a.record is not None:
                recorder_name = "fcp_bag_recorder"
                ch.start("recorder", "/" + recorder_name,
                         [py, "-u", "-m", "fcp_gait_ros.bag", "record", str(a.record), "--scenario",
                          self.scenario.source, "--node-name", recorder_name,
                          *self._record_meta(a.layout, cli=True)], role="recorder")
            if sim_local:
                self._start("sim", "/fcp/simulator", [py, "-u", "-m", SIM_MODULE, *self._sim_args(a.layout),
                                                      "--ros-args", *self.param_args], role="sim")
            if op_local:
                self._start("operator", "/fcp/operator", [py, "-u", "-m", OPERATOR_MODULE, *self._leg_args(),
                                                          "--ros-args", *self.param_args], role="operator")
            k = group_size(a.layout) or 1
            leg_argv = None
            for first in range(0, len(legs_local), k):
                group = [f"{side.value}{seg}" for seg, side in legs_local[first:first + k]]
                name, node = "leg_" + "-".join(group), ", ".join(f"/fcp/leg_{g}" for g in group)
                leg_argv = [py, "-u", "-m", LEG_MODULE, *group, *self._leg_args(), "--ros-args", *self.param_args]
                self._start(name, node, leg_argv, role="leg")
            nodes = len(ch.children)
            if leg_argv is not None and self._spare_wanted(legs_local):
                self.spare = WarmSpare(ch, spare_argv(leg_argv), self.say)
                self._start_spare()
            if self.server is not None:
                self.server.close()
                self.server = None
            spare = f": {nodes} nodes and a warm spare" if self.spare is not None else ""
            self.say(f"started {len(ch.children)} processes{spare} (logs in {self.run_dir / 'logs'})")
            forked = self._forked_line()
            if forked is not None:
                self.say(forked)
            if self.plan:
                self.injector = FaultInjector(self.plan, ch, self.say, self.cfg.sim.control_dt_s)
                for line in self.plan.describe(self.cfg.sim.control_dt_s):
                    self.say(f"planned fault: {line}")
        else:
            self._build_single_process(recorder=a.record)
            recorder_name = "fcp_bag_recorder" if a.record is not None else None
        self.sup = sup = Supervisor(self.context, self.cfg, expected_nodes=expected, schedule=self.schedule,
                                    total_ticks=self.ticks, drive=sim_local, quiet=a.quiet,
                                    recorder_node=recorder_name, startup_timeout_s=a.startup_timeout,
                                    out=self.out,
                                    clock_hooks=[self.injector.on_clock] if self.injector is not None else [])
        self.executor = ex = make_executor(self.context)
        ex.add_node(sup.node)
        if a.foxglove is not None:
            # the foxglove bridge library only with --foxglove
            from fcp_gait_ros.launch.foxglove import bridge_or_error
            self.foxglove, problem = bridge_or_error(self.context, a.foxglove, a.network)
            if problem:
                self.error(problem)
                self._stop_children()
                return EXIT_FAIL
            ex.add_node(self.foxglove.node)
            # always said (also with --quiet): the one thing a user needs to connect
            print(f"{PROG}: Foxglove: open connection {self.foxglove.url} "
                  f"(layout docs/foxglove/fcp_gait.json)", file=self.err, flush=True)
        for n in self.nodes:
            ex.add_node(n)
        last_poll = 0.0
        while True:
            ex.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if now - last_poll < 0.1:
                continue
            last_poll = now
            if self.stop.stopped:
                sup.finish_progress()
                self.say(f"stopping ({self.stop.reason})")
                if self.sim_node is not None and self.sim_node.state == "running":
                    self.sim_node.finish(interrupted=True)
                self._stop_children()
                return EXIT_INTERRUPTED
            if self.children is not None:
                dead = self.children.dead()
                sim_child = self.children.by_name("sim")
                if sim_child is not None and sim_child in dead and sim_child.poll() == 0 \
                        and (self.run_dir / "summary.json").is_file():
                    sim_child.expected_exit = True
                    if sup.phase not in ("interrupted",):
                        sup.phase = "finished"
                    dead = [c for c in dead if c is not sim_child]
                if dead:
                    code = self._handle_dead(dead)
                    if code is not None:
                        return code
                if self.spare is not None:
                    self.spare.poll(self._announced)
            if self.sim_node is not None and self.sim_node.done:
                sup.phase = "finished" if self.sim_node.state == "finished" else "interrupted"
            sup.poll()
            if sup.phase == "failed":
                sup.finish_progress()
                self.error(sup.error)
                self._stop_children()
                return EXIT_FAIL
            if sup.phase in ("finished", "interrupted"):
                sup.finish_progress()
                return self._finished(t0)

    def _build_single_process(self, recorder: Path | None) -> None:
        # the nodes (rclpy, PyBullet) only for the single-process layout: the processes launcher starts them as children
        from fcp_gait_ros.ros.leg_node import LegNode
        from fcp_gait_ros.ros.operator_node import OperatorNode
        from fcp_gait_ros.ros.sim_node import SimNode
        ros_args = ["--ros-args", *self.param_args]
        a = self.args
        log = self.run_dir / "logs" / "single-process.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        # the nodes' console output (rcutils writes to fd 2) goes to the log file; the
        # launcher keeps the terminal
        self._saved_err = os.dup(2)
        self._log_fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        terminal = os.fdopen(os.dup(self._saved_err), "w", buffering=1)
        self.err = terminal
        self.out = terminal if terminal.isatty() else _LineStream(terminal)
        os.dup2(self._log_fd, 2)
        self.say(f"all nodes in this process; their log: {log}")
        self.sim_node = SimNode(self.scenario, duration_s=self.ticks * self.cfg.sim.control_dt_s,
                                run_dir=self.run_dir, layout="single-process", realtime=a.realtime,
                                gui=a.gui, context=self.context, cli_args=ros_args, tick_times=a.tick_times,
                                snapshot_times=a.snapshot_times, animation_fps=a.animation)
        self._owned = [self.sim_node, OperatorNode(context=self.context, cli_args=ros_args,
                                                   scenario=self.scenario if self.plan else None)]
        for seg, side in leg_ids(self.cfg.robot.segments):
            if not self._lost_from_start(seg, side):
                self._owned.append(LegNode(f"{side.value}{seg}", context=self.context, cli_args=ros_args,
                                           scenario=self.scenario if self.plan else None))
        self.nodes = [o.node for o in self._owned]
        if recorder is not None:
            # the recorder (rosbags, mcap) only with --record
            from fcp_gait_ros.bag.recorder import Recorder
            self._recorder = Recorder("fcp_bag_recorder", str(recorder), None, "sim", context=self.context,
                                      **self._record_meta("single-process", cli=False))
            self.nodes.append(self._recorder)

    def _announced(self, pid: int) -> bool:
        """Has the process ``pid`` announced a node on /fcp/ready?"""
        return any(p == pid for _node, p, _t in self.sup.announcements)

    def _handle_dead(self, dead) -> int | None:
        """Children that exited during the run: the simulator ends it; a leg, the operator
        or the recorder is restarted (launch/faults.py Respawner) or ends it; a leg lost
        by plan is let go; a warm spare is noted and replaced (launch/spare.py).  None: the
        run goes on."""
        for c in [c for c in dead if c.role == SPARE_ROLE]:
            self.spare.died(c)
        dead = [c for c in dead if c.role != SPARE_ROLE]
        for c in dead:
            if c.role == "sim":
                return self._sim_died(c)
        for c in dead:
            restart, why = self.respawner.decide(c)
            code = describe_exit(c.poll())
            if c.planned is None and c.role in ("leg", "operator"):
                for node in c.node.split(", "):      # groups:K: every leg node of the process
                    self.sup.notice_exit(node)       # its neighbours and the simulator stop waiting
            if restart:
                self._restart(c, code, why)
            elif c.planned is not None:
                c.expected_exit = True
                self.say(f"{c.node} (pid {c.pid}) is gone ({code}): {why}; its neighbours relay around it")
            else:
                self.error(f"not restarting {c.node}: {why}")
                return self._child_died([c])
        return None

    def _restart(self, c, code: str, why: str) -> None:
        argv = list(c.argv)
        if c.role == "operator" and "--restore" not in argv:
            argv.insert(argv.index("--ros-args") if "--ros-args" in argv else len(argv), "--restore")
        if c.role == "recorder":
            argv, cut = self._next_bag(argv)
            self.cut_bags.append(cut)
        tick = self.sup.tick if self.sup is not None else None
        old = c.pid
        self.respawner.count(c)
        note = f"{code}; {why}"
        spare = c.role == "leg" and self.spare is not None and self.spare.take(c, note=note)
        if not spare:
            self.children.restart(c, argv, note=note)
        self.restarts.append({"node": c.node, "old_pid": old, "new_pid": c.pid, "exit": code, "why": why,
                              "tick": tick, "wall": time.monotonic(), "spare": spare})
        self.say(f"{c.node} (pid {old}) exited with {code}{'' if tick is None else f' at tick {tick}'}; "
                 f"restarted as pid {c.pid}{', the warm spare' if spare else ''} ({why})")

    def _next_bag(self, argv: list[str]) -> tuple[list[str], Path]:
        """A restarted recorder writes NAME.1.mcap, NAME.2.mcap, ...; the cut bag is returned."""
        i = argv.index("record") + 1
        cut = Path(argv[i])
        base = Path(str(self.args.record))
        n = 1
        while True:
            nxt = base.with_name(f"{base.stem}.{n}{base.suffix}")
            if not nxt.exists() and str(nxt) != argv[i]:
                break
            n += 1
        argv[i] = str(nxt)
        return argv, cut

    def _sim_died(self, c) -> int:
        self.sup.finish_progress()
        t = self.sup.tick
        when = f" at sim t={t * self.cfg.sim.control_dt_s:.2f} s" if t is not None else " during start-up"
        c.expected_exit = True
        self._stop_children()
        bag = f"; the bag {self.args.record} is closed" if self.args.record is not None else ""
        self.error(f"the simulator ({c.node}, pid {c.pid}) died with {describe_exit(c.poll())}{when}; the run "
                   f"cannot go on: every node stopped{bag} (log: {c.log_path})")
        return EXIT_FAIL

    def _child_died(self, dead) -> int:
        self.sup.finish_progress()
        t = self.sup.tick
        when = f" at sim t={t * self.cfg.sim.control_dt_s:.2f} s" if t is not None else " during start-up"
        for c in dead:
            self.error(f"node {c.node} ({c.name}, pid {c.pid}) died with {describe_exit(c.poll())}{when}; "
                       f"last lines of {c.log_path}:\n{tail(c.log_path)}")
        for c in dead:
            c.expected_exit = True
        self.say("stopping the run")
        self._stop_children()
        return EXIT_FAIL

    def _stop_children(self) -> None:
        if self.children is not None:
            for note in self.children.stop_all(last=("recorder",)):
                self.say(note)

    def _finished(self, t0: float) -> int:
        if not self.sup.drive:
            self._stop_children()
            self.say("the simulator (on another host) finished the run; nodes stopped")
            return EXIT_OK
        summary_path = self.run_dir / "summary.json"
        try:
            summary = json.loads(summary_path.read_text())
        except (OSError, ValueError):
            self._stop_children()
            self.error(f"the simulator reported the end of the run but wrote no summary ({summary_path})")
            return EXIT_FAIL
        summary["schedule_slips"] = len(self.sup.slips)
        self._add_fault_reports(summary)
        if self.sup.slips:
            summary["schedule_slip_notes"] = self.sup.slips
            for s in self.sup.slips:
                self.error(f"teleop schedule slip: {s} (the run is not comparable with the direct layout)")
        text = json.dumps(summary, indent=2) + "\n"
        summary_path.write_text(text)
        # only now stop the nodes: the recorder (stopped last) stores this summary, with the
        # schedule slips, in the bag (bag/recorder.py, fcp_gait_ros.result)
        self._stop_children()
        if self.args.summary is not None:
            self.args.summary.parent.mkdir(parents=True, exist_ok=True)
            self.args.summary.write_text(text)
        _final_line(summary, self.run_dir, self.err)
        return EXIT_INTERRUPTED if summary.get("interrupted") else EXIT_OK

    def _add_fault_reports(self, summary: dict) -> None:
        """The nodes' refused messages (from /fcp/rejections and the operator's status),
        the restarts and the fault actions into the summary."""
        end = time.monotonic() + 0.4                 # the last counts are at most 0.2 s old
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
        rejected = dict(summary.get("rejected_messages") or {})
        for node, counts in self.sup.rejections.items():
            rejected[node] = dict(counts)
        for o in getattr(self, "_owned", []):        # single-process: the nodes themselves
            counts = getattr(o, "rejected", None)
            if counts:
                rejected[o.node.get_fully_qualified_name()] = dict(counts)
        op = self.sup.op_status or {}
        if op.get("rejected_by"):
            rejected["/fcp/operator"] = {f"teleop: {k}": v for k, v in op["rejected_by"].items()}
        single_op = next((o for o in getattr(self, "_owned", []) if hasattr(o, "rejected_by")), None)
        if single_op is not None and single_op.rejected_by:
            rejected["/fcp/operator"] = {f"teleop: {k}": v for k, v in single_op.rejected_by.items()}
        summary["rejected_messages"] = rejected
        if self.restarts:
            t0 = self.sup.t_ready or 0.0
            summary["restarts"] = [dict(r, wall=round(r["wall"] - t0, 3)) for r in self.restarts]
            for r in summary["restarts"]:
                back = [t - t0 for n, pid, t in self.sup.announcements if n == r["node"] and pid == r["new_pid"]]
                r["announced_after_s"] = round(back[0] - r["wall"], 3) if back else None
        if self.spare is not None:
            summary["warm_spare"] = self.spare.report
        if self.injector is not None and self.injector.done:
            summary["fault_actions"] = [{"tick": k, "action": a, "node": n, "pid": p}
                                        for k, a, n, p in self.injector.done]
        if self.cut_bags:
            summary["recovered_bags"] = self._recover_cut_bags()

    def _recover_cut_bags(self) -> list[dict]:
        """Each cut bag recovered, then read with rosbags: its messages, the sim time of its
        last one and ``lost_s``, the sim time from the recorder's kill (the tick the launcher
        signalled it; a death it did not cause: the tick it saw the exit) to that message."""
        # rosbags and mcap (bag.reader) only when a restarted recorder left a cut bag
        from rosbags.highlevel import AnyReader

        from fcp_gait_ros.bag.reader import recover
        dt = self.cfg.sim.control_dt_s
        kills = sorted(k for k, action, node, _pid in (self.injector.done if self.injector is not None else [])
                       if node == "recorder" and action == "kill")
        restarts = [r for r in self.restarts if r["node"] == "/fcp_bag_recorder"]   # one per cut bag, in order
        out = []
        for cut, restart in zip(self.cut_bags, restarts):
            dst = cut.with_name(cut.stem + ".recovered.mcap")
            seen = restart["tick"]
            killed = max([k for k in kills if seen is None or k <= seen], default=seen)
            entry = {"bag": str(cut), "killed_at_s": None if killed is None else round(killed * dt, 3)}
            try:
                report = recover(cut, dst, overwrite=True)
                entry.update(recovered=str(dst), messages=report.message_count, chunks=report.chunk_count)
                with AnyReader([dst]) as reader:     # the recovered bag as rosbags reads it
                    entry["rosbags_messages"] = reader.message_count
                    # rosbags' end_time is one nanosecond after the latest message
                    last = (reader.end_time - 1) * 1e-9 if reader.message_count else None
                entry["last_message_s"] = None if last is None else round(last, 3)
                entry["lost_s"] = (round(entry["killed_at_s"] - entry["last_message_s"], 3)
                                   if last is not None and killed is not None else None)
                self.say(f"the recorder's cut bag {cut} recovered into {dst} ({report.message_count} messages, "
                         f"the last at sim t={entry['last_message_s']} s; killed at {entry['killed_at_s']} s)")
            except Exception as exc:                 # reported, the run's result stands
                entry["error"] = str(exc)
                self.error(f"could not recover or read the recorder's cut bag {cut}: {exc}")
            out.append(entry)
        return out

    def cleanup(self) -> None:
        try:
            if self.children is not None:
                self.children.stop_all(sigint_grace=2.0, sigterm_grace=2.0, last=("recorder",))
            for o in getattr(self, "_owned", []):
                try:
                    o.destroy()
                except Exception:
                    pass
            rec = getattr(self, "_recorder", None)
            if rec is not None:
                rec.close()
                rec.destroy_node()
            if self.sup is not None:
                self.sup.destroy()
            if self.foxglove is not None:
                self.foxglove.close()
        finally:
            if self.context is not None and self.context.ok():
                self.context.try_shutdown()
            if getattr(self, "_saved_err", None) is not None:
                os.dup2(self._saved_err, 2)


if __name__ == "__main__":
    sys.exit(main())
