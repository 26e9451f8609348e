"""The results file of a campaign, ``runs.jsonl``: one JSON line per finished run.

Append-only and keyed by ``run_id`` (fcp_gait_ros.campaign.plan): a re-run of the
campaign reads it, skips the runs already in it and appends the others, one line each,
written with a single ``write`` and flushed, so a killed campaign loses at most the line
being written.  Such a torn last line is reported, moved to ``runs.jsonl.corrupt`` and
cut off the file (so the next line starts clean); a bad line anywhere else is not the
trace of a kill and is an error naming the line.  When a ``run_id`` occurs twice (a
retried error), the later line holds.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["ResultsError", "ResultsFile"]


class ResultsError(ValueError):
    """The results file is damaged other than by a killed campaign."""


class ResultsFile:
    def __init__(self, path: Path):
        self.path = Path(path)
        self.records: dict[str, dict] = {}
        self.torn: str | None = None     # the torn last line found by load(), if any
        self._stream = None

    def load(self) -> dict[str, dict]:
        """Read the file (if any): run_id -> record.  A torn last line is set aside."""
        self.records = {}
        if not self.path.exists():
            return self.records
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        good_end = 0
        pos = 0
        for number, raw in enumerate(lines, start=1):
            end = pos + len(raw) + 1
            last = number == len(lines) or (number == len(lines) - 1 and lines[-1] == b"")
            if raw.strip():
                try:
                    record = json.loads(raw)
                    if not isinstance(record, dict) or not isinstance(record.get("run_id"), str):
                        raise ValueError("not a run record")
                except ValueError as exc:
                    if last:
                        self._set_aside(data[pos:].decode(errors="replace"), good_end)
                        break
                    raise ResultsError(f"{self.path}: line {number}: not a run record ({exc}); "
                                       "the file is damaged (a killed campaign tears only the last line)") from None
                self.records[record["run_id"]] = record
                good_end = min(end, len(data))
            pos = end
        if self.torn is None and data and not data.endswith(b"\n"):
            with open(self.path, "ab") as f:       # a whole last line without its newline
                f.write(b"\n")
        return self.records

    def _set_aside(self, text: str, good_end: int) -> None:
        self.torn = text
        with open(self.path.with_name(self.path.name + ".corrupt"), "a") as f:
            f.write(text.rstrip("\n") + "\n")
        with open(self.path, "r+b") as f:
            f.truncate(good_end)
            if good_end:
                f.seek(good_end - 1)
                if f.read(1) != b"\n":
                    f.write(b"\n")

    def append(self, record: dict) -> None:
        if self._stream is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = open(self.path, "a")
        self._stream.write(json.dumps(record, sort_keys=True) + "\n")
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self.records[record["run_id"]] = record

    def close(self) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None
