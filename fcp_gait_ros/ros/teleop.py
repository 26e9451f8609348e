"""``fcp-teleop``: command the robot from a terminal.

    fcp-teleop left            send one word on /fcp/teleop, exit 0
    fcp-teleop twist:0.2,0.1   a proportional command (linear.x m/s, angular.z rad/s), as a Twist would
    fcp-teleop                 interactive: arrow keys or w/a/d/s, q quits

The words are forward, left, right and stop (``fcp_gait_ros.core.allocation.COMMAND_WORDS``);
an unknown word is an error listing them (exit 2).  A single word is sent once the
operator's subscription is matched (``--timeout`` seconds at most, exit 1 otherwise)
and, when the operator's status topic is heard, the command it reports is printed.
In the interactive mode the terminal is switched to raw input (termios) and restored on
exit; without a terminal on stdin it reads one word per line instead.
"""
from __future__ import annotations

import argparse
import json
import os
import select
import sys
import termios
import time
import tty as ttymod

from fcp_gait_ros.core.allocation import COMMAND_WORDS
from fcp_gait_ros.core.operator_logic import Rejected, parse_twist_text
from fcp_gait_ros.ros.common import StopFlag, fail, init_context, make_executor, split_ros_args
from fcp_gait_ros.ros.topics import OPERATOR_STATUS, TELEOP, qos

__all__ = ["main", "KEYS", "key_to_word"]

PROG = "fcp-teleop"
#: key (as read from a raw terminal) -> teleop word
KEYS = {"w": "forward", "W": "forward", "\x1b[A": "forward",
        "a": "left", "A": "left", "\x1b[D": "left",
        "d": "right", "D": "right", "\x1b[C": "right",
        "s": "stop", "S": "stop", " ": "stop", "\x1b[B": "stop"}
QUIT = {"q", "Q", "\x03", "\x04"}
HELP = ("keys: w / up = forward, a / left = left, d / right = right, s / down / space = stop, q = quit")


def key_to_word(key: str) -> str | None:
    return KEYS.get(key)


def _valid(word: str) -> bool:
    """A word, or ``twist:LINEAR_X,ANGULAR_Z``."""
    if word in COMMAND_WORDS:
        return True
    try:
        parse_twist_text(word)
    except Rejected:
        return False
    return True


class _Teleop:
    def __init__(self, context):
        import rclpy  # rclpy loads with the node, not with the module (key_to_word etc. need no ROS)
        from std_msgs.msg import String
        self.node = context_node = rclpy.create_node("fcp_teleop", context=context,
                                                     start_parameter_services=False)
        self.pub = context_node.create_publisher(String, TELEOP, qos())
        self.sub = context_node.create_subscription(String, OPERATOR_STATUS, self._on_status, qos())
        self.status: dict | None = None
        self._String = String

    def _on_status(self, msg) -> None:
        try:
            self.status = json.loads(msg.data)
        except ValueError:
            pass

    def send(self, word: str) -> None:
        m = self._String()
        m.data = word
        self.pub.publish(m)

    def matched(self) -> bool:
        return self.pub.get_subscription_count() > 0


def _spin_for(executor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return
        executor.spin_once(timeout_sec=min(left, 0.05))


def _one_word(word: str, timeout: float, ros_args) -> int:
    stop = StopFlag().install()
    context = init_context([PROG] + ros_args)
    tele = None
    try:
        tele = _Teleop(context)
        ex = make_executor(context)
        ex.add_node(tele.node)
        end = time.monotonic() + timeout
        while not tele.matched():
            if stop.stopped:
                return 130
            if time.monotonic() > end:
                return fail(PROG, f"no operator is listening on {TELEOP} (waited {timeout:.0f} s; is the "
                                  "graph running, with the same ROS_DOMAIN_ID?)", 1)
            ex.spin_once(timeout_sec=0.05)
        before = tele.status
        tele.send(word)
        # wait briefly for the operator's answer (status), then make sure the message left
        end = time.monotonic() + 2.0
        while time.monotonic() < end and not stop.stopped:
            ex.spin_once(timeout_sec=0.05)
            if tele.status is not None and tele.status is not before and \
                    tele.status.get("accepted", 0) > (before or {}).get("accepted", -1):
                break
        st = tele.status
        if st is not None:
            print(f"{PROG}: sent '{word}'; operator: {st.get('command')} (sequence {st.get('sequence')})")
        else:
            print(f"{PROG}: sent '{word}'")
        return 0
    finally:
        if tele is not None:
            tele.node.destroy_node()
        if context.ok():
            context.try_shutdown()


def _read_key(fd: int, timeout: float) -> str | None:
    r, _, _ = select.select([fd], [], [], timeout)
    if not r:
        return None
    data = os.read(fd, 1)
    if data == b"\x1b":
        # an escape sequence (arrow keys: ESC [ A..D)
        r, _, _ = select.select([fd], [], [], 0.05)
        if r:
            data += os.read(fd, 2)
    return data.decode(errors="replace")


def _interactive(timeout: float, ros_args) -> int:
    stop = StopFlag().install()
    context = init_context([PROG] + ros_args)
    tele = None
    tty = sys.stdin.isatty()
    saved = None
    try:
        tele = _Teleop(context)
        ex = make_executor(context)
        ex.add_node(tele.node)
        print(f"{PROG}: {HELP}" if tty else f"{PROG}: reading one word per line from stdin "
              f"({', '.join(COMMAND_WORDS)}; 'q' quits)", flush=True)
        if tty:
            fd = sys.stdin.fileno()
            saved = termios.tcgetattr(fd)
            ttymod.setcbreak(fd)
        last_status = None
        buffer, pending_lines = "", []
        while not stop.stopped:
            ex.spin_once(timeout_sec=0.02)
            if tele.status is not None and tele.status is not last_status:
                last_status = tele.status
                line = (f"operator: {last_status.get('command')} (sequence {last_status.get('sequence')}, "
                        f"tick {last_status.get('tick')})")
                print(("\r" + line + "\x1b[K") if tty else line, end="" if tty else "\n", flush=True)
            if tty:
                key = _read_key(sys.stdin.fileno(), 0.05)
                if key is None:
                    continue
                if key in QUIT:
                    break
                word = key_to_word(key)
                if word is None:
                    continue
            else:
                if not pending_lines:
                    r, _, _ = select.select([sys.stdin.fileno()], [], [], 0.05)
                    if not r:
                        continue
                    chunk = os.read(sys.stdin.fileno(), 4096)
                    if not chunk:
                        break
                    buffer += chunk.decode(errors="replace")
                    *lines, buffer = buffer.split("\n")
                    pending_lines.extend(lines)
                    continue
                word = pending_lines.pop(0).strip().lower()
                if not word:
                    continue
                if word in ("q", "quit", "exit"):
                    break
                if not _valid(word):
                    print(f"{PROG}: unknown word {word!r}; expected one of: {', '.join(COMMAND_WORDS)}",
                          file=sys.stderr, flush=True)
                    continue
            if not tele.matched():
                # a word sent before the operator's subscription is matched would be lost
                end = time.monotonic() + timeout
                while not tele.matched() and time.monotonic() < end and not stop.stopped:
                    ex.spin_once(timeout_sec=0.05)
                if not tele.matched():
                    print(f"\n{PROG}: warning: no operator is listening on {TELEOP}; '{word}' sent anyway",
                          file=sys.stderr, flush=True)
            tele.send(word)
        return 0
    finally:
        if saved is not None:
            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, saved)
            print()
        if tele is not None:
            tele.node.destroy_node()
        if context.ok():
            context.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog=PROG, description="Send teleop commands to the FCP operator.",
                                     epilog=HELP)
    parser.add_argument("word", nargs="?", help=f"one of: {', '.join(COMMAND_WORDS)} (none: interactive)")
    parser.add_argument("--timeout", type=float, default=10.0,
                        help="seconds to wait for the operator (default 10)")
    args = parser.parse_args(own)
    if args.word is not None:
        word = args.word.strip().lower()
        if not _valid(word):
            return fail(PROG, f"unknown command {args.word!r}; expected one of: {', '.join(COMMAND_WORDS)}")
        return _one_word(word, args.timeout, ros_args)
    return _interactive(args.timeout, ros_args)


if __name__ == "__main__":
    sys.exit(main())
