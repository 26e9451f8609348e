"""The fault floors of docs/graph.md ("Failure model") as a table, from the results files of
fault campaigns (``config/families/faults_processes.yaml``, ``faults_recorder.yaml``).

    python -m fcp_gait_ros.campaign.floors runs/campaigns/faults_processes runs/campaigns/faults_recorder
                                           [--markdown FILE]

Each run of the given campaign folders (``DIR/runs.jsonl``) is sorted by the faults of its
cell (the grid's ``faults``; else its summary's): a kill of a leg node that is restarted,
a stop (SIGSTOP / SIGCONT) of a leg node, a kill of the recorder, or none (the unfaulted
reference; a run with other faults is left out).  One row per floor:

* **kill -9 of one leg node, respawned**: every run completed (status ok, every tick, not
  interrupted), not fallen, forward >= 85 % of the unfaulted run's of the same seed (and
  layout), the node back in the lockstep within 2 s of wall time (its ``faults`` entry's
  ``wall_out_s``), the trajectory equal to the direct layout's (``equal_to_direct``, the
  campaign's ``compare_direct``);
* **SIGSTOP of a leg node, SIGCONT 3 s later**: completed, not fallen;
* **kill -9 of the recorder**: completed, at most 1 s of the cut bag's messages lost
  (``recovered_bags[].lost_s``), the recovered bag read by rosbags (its message count).

Then one line per run with the values behind the rows.  A floor holds when every one of
its trials meets every one of its bounds; a bound no run could be judged on (no reference
run, no comparison) says so.
"""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = ["FORWARD_RATIO_MIN", "REJOIN_WALL_S_MAX", "BAG_LOST_S_MAX", "classify", "trials", "floor_rows",
           "floor_table", "read_records", "main"]

FORWARD_RATIO_MIN = 0.85
REJOIN_WALL_S_MAX = 2.0
BAG_LOST_S_MAX = 1.0
PROG = "python -m fcp_gait_ros.campaign.floors"


def _entries(record: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    """The run's fault entries as planned: its cell's ``faults`` (also for a run that
    raised), else what its summary reports."""
    cell = record.get("cell") or {}
    if isinstance(cell.get("faults"), list):
        return [f for f in cell["faults"] if isinstance(f, Mapping)]
    summary = record.get("summary") or {}
    return [{"fault": "kill" if f.get("fault") == "kill" else f.get("fault"),
             "node": str(f.get("node", "")).removeprefix("leg_"),
             **({"respawn": False} if f.get("fault") == "lost" else {})}
            for f in summary.get("faults") or [] if f.get("planned", True)]


def classify(record: Mapping[str, Any]) -> str | None:
    """``reference``, ``kill`` (a leg, restarted), ``stop`` (a leg), ``recorder`` (killed),
    or None (other faults, or more than one)."""
    entries = _entries(record)
    if not entries:
        return "reference"
    if len(entries) != 1:
        return None
    f = entries[0]
    node = str(f.get("node", ""))
    if f.get("fault") == "kill" and node == "recorder":
        return "recorder"
    if node in ("operator", "recorder", ""):
        return None
    if f.get("fault") == "kill" and f.get("respawn") is not False:
        return "kill"
    if f.get("fault") == "stop":
        return "stop"
    return None


def _completed(record: Mapping[str, Any]) -> bool:
    s = record.get("summary") or {}
    return record.get("status") == "ok" and not s.get("interrupted") and s.get("ticks") == record.get("ticks")


def _leg_kill(summary: Mapping[str, Any]) -> Mapping[str, Any] | None:
    return next((f for f in summary.get("faults") or []
                 if f.get("fault") == "kill" and str(f.get("node", "")).startswith("leg_")), None)


def _label(record: Mapping[str, Any]) -> str:
    entries = _entries(record)
    if not entries:
        return "none"
    parts = []
    for f in entries:
        what = f"{f.get('fault')} {f.get('node')} at {f.get('t')} s"
        if f.get("duration_s") is not None:
            what += f" for {f['duration_s']} s"
        parts.append(what)
    return "; ".join(parts)


def trials(records: Iterable[Mapping[str, Any]]) -> list[dict]:
    """One row per run with a floor's faults (or none): its kind and the values the floors
    judge (None: not measured)."""
    records = list(records)
    reference: dict[tuple, float] = {}
    for rec in records:
        if classify(rec) == "reference" and _completed(rec):
            reference[(rec.get("seed"), rec.get("layout", "direct"))] = rec["summary"]["forward_m"]
    out = []
    for rec in records:
        kind = classify(rec)
        if kind is None:
            continue
        s = rec.get("summary") or {}
        ok = _completed(rec)
        ref = reference.get((rec.get("seed"), rec.get("layout", "direct")))
        row = {"kind": kind, "fault": _label(rec), "seed": rec.get("seed"), "layout": rec.get("layout", "direct"),
               "status": rec.get("status"), "completed": ok, "error": rec.get("error"),
               "fallen": s.get("fallen") if ok else None, "forward_m": s.get("forward_m") if ok else None,
               "forward_ratio": (s["forward_m"] / ref) if ok and ref else None,
               "equal_to_direct": rec.get("equal_to_direct"), "wall_out_s": None, "lost_s": None,
               "bag_read": None}
        if ok and kind == "kill":
            f = _leg_kill(s)
            row["wall_out_s"] = None if f is None else f.get("wall_out_s")
        if ok and kind == "recorder":
            bags = s.get("recovered_bags") or []
            lost = [b.get("lost_s") for b in bags]
            row["lost_s"] = max(lost) if lost and None not in lost else None
            row["bag_read"] = bool(bags) and all((b.get("rosbags_messages") or 0) > 0
                                                 and b.get("rosbags_messages") == b.get("messages") for b in bags)
        out.append(row)
    return out


def _count(rows: list[dict], test) -> tuple[int, int]:
    """(passed, judged) of ``test`` (True / False / None: not judged) over ``rows``."""
    verdicts = [test(r) for r in rows]
    return sum(1 for v in verdicts if v is True), sum(1 for v in verdicts if v is not None)


def _part(name: str, passed: int, judged: int, n: int, extra: str = "") -> tuple[str, bool]:
    text = f"{name} {passed}/{judged}" + (f" ({n - judged} not judged)" if judged < n else "") + extra
    return text, judged == n and passed == n


def floor_rows(rows: list[dict]) -> list[dict]:
    """One row per floor: ``kind``, ``floor``, ``trials``, ``result`` (text), ``holds`` (bool;
    None: no trial)."""
    out = []
    done = lambda r: r["completed"]                                   # noqa: E731
    standing = lambda r: (r["fallen"] is False) if r["completed"] else None    # noqa: E731
    specs = [
        ("kill", "kill -9 of one leg node (respawned, rejoins 0.5 s later)", [
            ("completed", done, ""),
            ("not fallen", standing, ""),
            (f"forward >= {FORWARD_RATIO_MIN:.0%} of the unfaulted run's",
             lambda r: None if r["forward_ratio"] is None else r["forward_ratio"] >= FORWARD_RATIO_MIN, "ratio"),
            (f"back in the lockstep within {REJOIN_WALL_S_MAX:g} s wall",
             lambda r: None if not r["completed"]
             else (r["wall_out_s"] is not None and r["wall_out_s"] <= REJOIN_WALL_S_MAX), "wall_out_s"),
            ("trajectory equal to the direct layout's",
             lambda r: None if not r["completed"] or r["equal_to_direct"] is None else r["equal_to_direct"], ""),
        ]),
        ("stop", "SIGSTOP of a leg node, SIGCONT 3 s later", [
            ("completed", done, ""),
            ("not fallen", standing, ""),
        ]),
        ("recorder", "kill -9 of the recorder (respawned into a new bag)", [
            ("completed", done, ""),
            (f"<= {BAG_LOST_S_MAX:g} s of messages lost",
             lambda r: None if not r["completed"] else (r["lost_s"] is not None and r["lost_s"] <= BAG_LOST_S_MAX),
             "lost_s"),
            ("recovered bag read by rosbags", lambda r: None if not r["completed"] else bool(r["bag_read"]), ""),
        ]),
    ]
    for kind, title, bounds in specs:
        rs = [r for r in rows if r["kind"] == kind]
        if not rs:
            out.append({"kind": kind, "floor": title, "trials": 0, "result": "no trial", "holds": None})
            continue
        parts, holds = [], True
        for name, test, value in bounds:
            extra = ""
            vals = [r[{"ratio": "forward_ratio"}.get(value, value)] for r in rs] if value else []
            vals = [v for v in vals if v is not None]
            if vals:
                worst = min(vals) if value == "ratio" else max(vals)
                extra = f" ({'min' if value == 'ratio' else 'max'} {worst:.2f}{'' if value == 'ratio' else ' s'})"
            text, ok = _part(name, *_count(rs, test), len(rs), extra)
            parts.append(text)
            holds = holds and ok
        if kind == "stop":
            ratios = [r["forward_ratio"] for r in rs if r["forward_ratio"] is not None]
            eq = _count(rs, lambda r: r["equal_to_direct"])
            if ratios:
                parts.append(f"forward {min(ratios):.2f}..{max(ratios):.2f} of the unfaulted run's")
            if eq[1]:
                parts.append(f"equal to direct {eq[0]}/{eq[1]}")
        if kind == "recorder":
            eq = _count(rs, lambda r: r["equal_to_direct"])
            if eq[1]:
                parts.append(f"equal to direct {eq[0]}/{eq[1]}")
        out.append({"kind": kind, "floor": title, "trials": len(rs), "result": "; ".join(parts), "holds": holds})
    return out


def _f(value, fmt: str) -> str:
    return "–" if value is None else fmt.format(value)


def floor_table(records: Iterable[Mapping[str, Any]], sources: Iterable[str] = ()) -> str:
    """The floors and the runs behind them, as Markdown."""
    rows = trials(records)
    lines = ["| floor | trials | result | holds |", "|---|---|---|---|"]
    for f in floor_rows(rows):
        holds = "–" if f["holds"] is None else ("yes" if f["holds"] else "**no**")
        lines.append(f"| {f['floor']} | {f['trials']} | {f['result']} | {holds} |")
    refs = [r for r in rows if r["kind"] == "reference"]
    lines += ["", "Unfaulted reference: " + (", ".join(
        f"seed {r['seed']} ({r['layout']}) {_f(r['forward_m'], '{:.2f}')} m" for r in refs) or "none") + ".", "",
        "| fault | seed | layout | status | fallen | forward m | / unfaulted | wall out s | lost s | equal to direct |",
        "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["kind"] == "reference":
            continue
        status = r["status"] if r["completed"] or r["status"] != "ok" else "incomplete"
        if r["error"]:
            status += f": {r['error']}"
        lines.append(f"| {r['fault']} | {r['seed']} | {r['layout']} | {status} | {_f(r['fallen'], '{}')} | "
                     f"{_f(r['forward_m'], '{:.2f}')} | {_f(r['forward_ratio'], '{:.2f}')} | "
                     f"{_f(r['wall_out_s'], '{:.2f}')} | {_f(r['lost_s'], '{:.2f}')} | {_f(r['equal_to_direct'], '{}')} |")
    sources = list(sources)
    if sources:
        lines += ["", "From " + ", ".join(f"`{s}`" for s in sources) + f" (`{PROG} {' '.join(sources)}`)."]
    return "\n".join(lines) + "\n"


def read_records(path: Path) -> list[dict]:
    """The runs of a results file, read only (a line being written at the end is skipped;
    a run_id that occurs twice: the later line)."""
    records: dict[str, dict] = {}
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            continue                       # a torn line (a campaign writing or killed); fcp-campaign sets it aside
        if isinstance(rec, dict) and isinstance(rec.get("run_id"), str):
            records[rec["run_id"]] = rec
    return list(records.values())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description="The fault floors (docs/graph.md) from fault campaigns' "
                                "results files.")
    p.add_argument("campaigns", nargs="+", type=Path, help="campaign folders (with runs.jsonl) or runs.jsonl files")
    p.add_argument("--markdown", type=Path, default=None, metavar="FILE", help="also write the table here")
    args = p.parse_args(argv)
    records: list[dict] = []
    for path in args.campaigns:
        f = path if path.suffix == ".jsonl" else path / "runs.jsonl"
        if not f.is_file():
            print(f"{PROG}: error: {f}: no such results file", file=sys.stderr)
            return 2
        records += read_records(f)
    text = floor_table(records, [str(p) for p in args.campaigns])
    sys.stdout.write(text)
    if args.markdown is not None:
        args.markdown.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
