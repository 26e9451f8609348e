"""``fcp-bag record|play|info|recover|resim``: ros2 MCAP bags (docs/bags.md; ``--help``).

Errors are one line on stderr (``fcp-bag: error: ...``), exit code 1 (2 for command-line
usage errors and for a bag ``resim`` cannot use); no traceback (``FCP_BAG_DEBUG=1`` shows
it).  Arguments after ``--ros-args`` go to rclpy.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path

from fcp_gait_ros.bag import resim
from fcp_gait_ros.bag.errors import BagError
from fcp_gait_ros.bag.reader import BagReader, recover
from fcp_gait_ros.bag.summary import run_summary
from fcp_gait_ros.bag.writer import DEFAULT_CHUNK_SIZE, Attachment

__all__ = ["main", "format_info"]

_PROG = "fcp-bag"


def _err(text: str, kind: str = "error") -> None:
    print(f"{_PROG}: {kind}: {' '.join(str(text).split())}", file=sys.stderr)


def _warn(text: str) -> None:
    _err(text, "warning")


# -- info -------------------------------------------------------------------------------
def _size(n: float) -> str:
    if n < 1024:
        return f"{int(n)} B"
    for unit in ("KiB", "MiB", "GiB"):
        n /= 1024
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}"


def _time(ns: int, sim: bool) -> str:
    if sim or ns < 10**17:  # sim time starts near 0; wall time is > 1973
        return f"{ns / 1e9:.6f} s"
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(ns / 1e9)) + f".{ns % 10**9:09d} ({ns / 1e9:.6f})"


def format_info(reader: BagReader) -> list[str]:
    """The lines ``fcp-bag info`` prints (before the run summary)."""
    metadata, topics, chunks = reader.metadata(), list(reader.topics().values()), reader.summary.chunk_indexes
    meta = metadata.get("fcp_gait_ros", {})
    sim = meta.get("clock") == "sim"
    dur = reader.duration / 1e9
    n = reader.message_count
    state = "complete, indexed" if reader.complete else \
        "INCOMPLETE: no summary (read by the recovery scan; 'fcp-bag recover' rewrites it complete)"
    lines = [
        f"Files:             {reader.path}",
        f"Bag size:          {_size(reader.size)}",
        f"Storage id:        mcap (profile {reader.header.profile}; written by {reader.header.library})",
        f"State:             {state}",
        f"Duration:          {dur:.6f} s",
        f"Start:             {_time(reader.start_time, sim) if n else '-'}",
        f"End:               {_time(reader.end_time, sim) if n else '-'}",
        f"Clock:             {meta.get('clock', 'unknown')}",
        f"Messages:          {n}",
        f"Chunks:            {len(chunks)} ({', '.join(sorted({c.compression or 'none' for c in chunks})) or '-'})",
        f"Topic information: {len(topics)} topics",
    ]
    width = max((len(t.topic) for t in topics), default=0)
    twidth = max((len(t.type) for t in topics), default=0)
    for t in topics:
        rate = f"{t.message_count / dur:9.2f} Hz" if dur > 0 else "        - Hz"
        mark = "" if t.installed else "  (type not installed)"
        lines.append(f"  {t.topic:<{width}}  {t.type:<{twidth}}  {t.message_count:>9}  {rate}"
                     f"  {t.message_encoding}{mark}")
    for name, data in metadata.items():
        lines.append(f"Metadata '{name}':")
        for key in sorted(data):
            value = " ".join(data[key].split())
            if len(value) > 100:
                value = value[:97] + "..."
            lines.append(f"  {key}: {value}")
    if reader.attachments():
        lines.append("Attachments:")
        for name, media, size in reader.attachments():
            lines.append(f"  {name} ({media}, {_size(size)})")
    return lines


def _cmd_info(args) -> int:
    with BagReader(args.bag) as reader:
        for w in reader.warnings:
            _warn(w)
        if args.verify:
            reader.verify()
        if args.json:
            print(json.dumps({
                "path": str(reader.path), "size": reader.size, "complete": reader.complete,
                "message_count": reader.message_count, "start_time": reader.start_time,
                "end_time": reader.end_time, "duration": reader.duration,
                "chunk_count": len(reader.summary.chunk_indexes), "library": reader.header.library,
                "topics": [{"topic": t.topic, "type": t.type, "count": t.message_count,
                            "type_hash": t.type_hash, "installed": t.installed} for t in reader.topics().values()],
                "metadata": reader.metadata(), "attachments": [list(a) for a in reader.attachments()]}, indent=2))
            return 0
        for line in format_info(reader):
            print(line)
        missing = [t.topic for t in reader.topics().values() if not t.installed]
        if missing:
            _warn(f"types not installed for {', '.join(missing)}: they cannot be played or decoded here")
        section = run_summary(reader)
        if section:
            print("Run summary:")
            for line in section:
                print(f"  {line}")
        if args.verify:
            print("Verified:          every chunk decompresses and matches its CRC")
    return 0


# -- recover ----------------------------------------------------------------------------
def _cmd_recover(args) -> int:
    src = Path(args.bag)
    dst = Path(args.output) if args.output else src.with_name(src.stem + ".recovered.mcap")
    report = recover(src, dst, overwrite=args.overwrite)
    for w in report.warnings:
        _warn(w)
    state = "complete" if report.source_complete else "incomplete"
    print(f"recovered {report.message_count} messages in {report.chunk_count} chunk(s) from {state} {src} into {dst}")
    return 0


# -- ROS commands -----------------------------------------------------------------------
class _StopFlag:
    """SIGINT/SIGTERM handler: sets ``stopped`` and calls the callbacks (Player.stop)."""

    def __init__(self):
        self.stopped, self.callbacks = False, []
        signal.signal(signal.SIGINT, self)
        signal.signal(signal.SIGTERM, self)

    def __call__(self, signum, frame):
        self.stopped = True
        for cb in self.callbacks:
            cb()


@contextmanager
def _ros(ros_args: list[str]):
    """(rclpy, stop flag) for record and play: rclpy initialised without its signal handlers,
    shut down at the end."""
    flag = _StopFlag()
    import rclpy  # rclpy (slow to import) only for record and play
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=["fcp-bag"] + ros_args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield rclpy, flag
    finally:
        if rclpy.ok():
            rclpy.shutdown()


def _cmd_record(args, ros_args) -> int:
    bad = [item for item in args.meta or () if "=" not in item]
    if bad:
        raise BagError(f"--meta expects KEY=VALUE, got {bad[0]!r}")
    metadata = {k.strip(): v for k, _, v in (item.partition("=") for item in args.meta or ())}
    attachments = [Attachment.from_file(p) for p in args.attach or ()]
    if args.scenario:
        scen = Path(args.scenario)
        attachments.append(Attachment.from_file(scen))
        metadata.setdefault("scenario", scen.stem)
        metadata.setdefault("scenario_file", scen.name)
    if args.parameters:
        params = Path(args.parameters)
        try:
            metadata.setdefault("parameters", params.read_text(encoding="utf-8"))
        except OSError as err:
            raise BagError(f"cannot read parameter file {params}: {err.strerror}") from None
    topics = args.topics or args.regex or None
    if args.nice:
        # a lower CPU priority: the recorder drains its DDS queues when the graph's
        # lockstep critical path leaves a core idle, instead of competing with it
        try:
            os.nice(args.nice)
        except OSError as err:
            _warn(f"--nice {args.nice}: {err.strerror}")
    with _ros(ros_args) as (rclpy, flag):
        from rclpy.experimental import EventsExecutor  # (rclpy: see _ros)

        from fcp_gait_ros.bag.recorder import Recorder  # an rclpy node (see _ros)
        recorder = Recorder(args.node_name, args.output, topics, args.clock, exclude=args.exclude,
                            include_hidden=args.include_hidden, metadata=metadata, attachments=attachments,
                            chunk_size=args.chunk_size, overwrite=args.overwrite, summary_file=args.summary_file)
        try:
            print(f"{_PROG}: recording to {args.output} (clock: {args.clock}); Ctrl-C stops", file=sys.stderr, flush=True)
            executor = EventsExecutor()
            executor.add_node(recorder)
            deadline = math.inf if args.duration is None else time.monotonic() + args.duration
            while not flag.stopped and rclpy.ok() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
        finally:
            recorder.destroy_node()                 # (closes the bag)
    if recorder.error is not None:
        _err(recorder.error)
        return 1
    print(f"{_PROG}: wrote {recorder.message_count} messages on {len(recorder.topics_recorded)} "
          f"topics to {args.output}", file=sys.stderr)
    return 0


def _cmd_play(args, ros_args) -> int:
    tty = sys.stderr.isatty()

    def progress(p):
        if args.quiet:
            return
        line = f"[{p.bag_time:9.3f} / {p.total:9.3f} s] {p.messages} messages" + (
            f" (loop {p.loop + 1})" if args.loop else "")
        if tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif p.bag_time >= p.total:
            print(line, file=sys.stderr, flush=True)

    with BagReader(args.bag) as reader, _ros(ros_args) as (rclpy, flag):
        from fcp_gait_ros.bag.player import Player  # rclpy (see _ros)
        node, player = rclpy.create_node(args.node_name), None
        try:
            player = Player(node, reader, rate=args.rate, start=args.start, duration=args.duration,
                            topics=args.topics, loop=args.loop, clock=not args.no_clock,
                            wait_for_subscribers=args.wait_for_subscribers, progress=progress, warn=_warn)
            flag.callbacks.append(player.stop)
            if flag.stopped:
                player.stop()
            result = player.play()
        finally:
            if player is not None:
                player.close()
            node.destroy_node()
    if not args.quiet:
        print(("\n" if tty else "") + f"{_PROG}: published {result.messages} messages in {result.wall_time:.2f} s"
              + (" (stopped)" if result.stopped else ""), file=sys.stderr)
    return 0


# -- parser -----------------------------------------------------------------------------
def _float_pos(text: str) -> float:
    if (v := float(text)) <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text}")
    return v


def _float_nonneg(text: str) -> float:
    if (v := float(text)) < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {text}")
    return v


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=_PROG, description="Record, replay, inspect and recover ros2 MCAP bags "
                                     "(readable by rosbag2, Foxglove and rosbags).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("record", help="record topics of a running graph")
    p.add_argument("output", help="bag file to create (.mcap)")
    sel = p.add_mutually_exclusive_group()
    sel.add_argument("-t", "--topics", nargs="+", metavar="TOPIC", help="topics to record")
    sel.add_argument("-e", "--regex", metavar="RE", help="record topics matching RE (search)")
    p.add_argument("-x", "--exclude", metavar="RE", help="do not record topics matching RE")
    p.add_argument("--include-hidden", action="store_true", help="also hidden topics (_*)")
    p.add_argument("--clock", choices=("sim", "wall"), default="sim",
                   help="log-time clock: latest /clock (sim, default) or wall time")
    p.add_argument("--scenario", metavar="FILE", help="scenario file: metadata + attachment")
    p.add_argument("--parameters", metavar="FILE", help="parameter file stored in metadata")
    p.add_argument("--meta", nargs="+", metavar="KEY=VALUE", help="extra metadata")
    p.add_argument("--attach", nargs="+", metavar="FILE", help="files to attach")
    p.add_argument("--summary-file", metavar="FILE",
                   help="run summary JSON to store in the bag at the end (fcp-launch passes "
                        "the run folder's summary.json)")
    p.add_argument("--duration", type=_float_pos, metavar="S", help="stop after S wall seconds")
    p.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE, metavar="BYTES",
                   help="uncompressed chunk size (default 1 MiB)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.add_argument("--nice", type=int, default=0, metavar="N",
                   help="lower the recorder's CPU priority by N (fcp-launch --record uses 10)")
    p.add_argument("--node-name", default="fcp_bag_recorder")

    p = sub.add_parser("play", help="republish a bag with its recorded timing")
    p.add_argument("bag")
    p.add_argument("-r", "--rate", type=_float_pos, default=1.0, help="speed factor")
    p.add_argument("--start", type=_float_nonneg, default=None, metavar="S",
                   help="start S seconds after the first message")
    p.add_argument("--duration", type=_float_pos, default=None, metavar="S", help="play S seconds of the bag")
    p.add_argument("-t", "--topics", nargs="+", metavar="TOPIC", help="topics to play")
    p.add_argument("-l", "--loop", action="store_true", help="repeat until Ctrl-C")
    p.add_argument("--no-clock", action="store_true", help="do not publish /clock")
    p.add_argument("--wait-for-subscribers", type=_float_nonneg, default=0.0, metavar="S",
                   help="wait up to S seconds for every topic to have a subscriber")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress")
    p.add_argument("--node-name", default="fcp_bag_player")

    p = sub.add_parser("info", help="topics, types, counts, rates, duration, metadata")
    p.add_argument("bag")
    p.add_argument("--verify", action="store_true", help="also check every chunk's CRC")
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = sub.add_parser("recover", help="rewrite an interrupted bag as a complete file")
    p.add_argument("bag")
    p.add_argument("-o", "--output", help="output file (default: <bag>.recovered.mcap)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")

    resim.add_arguments(sub.add_parser("resim", help=resim.__doc__.strip().splitlines()[0]))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    try:
        args = build_parser().parse_args(argv)
        if args.command in ("record", "play"):
            return (_cmd_record if args.command == "record" else _cmd_play)(args, ros_args)
        return {"info": _cmd_info, "recover": _cmd_recover, "resim": resim.run}[args.command](args)
    except BagError as err:
        _err(err)
        return err.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 1
    except Exception as err:  # no traceback for users; FCP_BAG_DEBUG=1 shows it
        if os.environ.get("FCP_BAG_DEBUG"):
            raise
        _err(f"{type(err).__name__}: {err} (FCP_BAG_DEBUG=1 shows the traceback)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
