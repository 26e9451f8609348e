"""What a bag must carry to be re-simulated: the run metadata the launcher gives the recorder
(docs/bags.md, "What fcp-launch --record stores"; :mod:`fcp_gait_ros.bag.recorded` reads it
back): in the ``fcp_gait_ros`` record (written at open, so it survives a killed recorder) the
scenario as run (``scenario_resolved``, :func:`scenario_to_dict`; the file as an attachment),
the full parameter set (``parameters``, flat JSON), ``ticks``, ``duration_s``,
``control_dt_s``, ``seed``, ``layout``; at close, :data:`RESULT_METADATA` with the
simulator's run summary.  No rclpy, no pybullet.
"""
from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from fcp_gait_ros.bag.writer import Attachment
from fcp_gait_ros.core.config import flatten
from fcp_gait_ros.sim.machine import trajectory_environment

__all__ = ["RESULT_METADATA", "RECORDER_NICE", "run_metadata", "scenario_to_dict",
           "scenario_attachment", "recorder_cli_args", "recorder_nice", "recorder_kwargs"]

RESULT_METADATA = "fcp_gait_ros.result"     # = recorder.RESULT_METADATA (no rclpy import here)
#: ``fcp-launch --record`` runs its recorder process at this niceness (docs/bags.md, "Cost")
RECORDER_NICE = 10
PARAMETERS_FORMAT = "flat-json"


def scenario_to_dict(scenario) -> dict:
    """A :class:`~fcp_gait_ros.core.scenario.Scenario` in the scenario-file schema
    (``parse_scenario`` of the result gives the same scenario back)."""
    terrain = {k: (list(v) if isinstance(v, tuple) else v)
               for k, v in dataclasses.asdict(scenario.terrain).items() if v is not None}
    out = {"name": scenario.name, "description": scenario.description,
           "duration_s": scenario.duration_s, "terrain": terrain,
           "commands": [{"t": c.t, "command": c.command} if c.twist is None else
                        {"t": c.t, "twist": dataclasses.asdict(c.twist)} for c in scenario.commands]}
    if getattr(scenario, "faults", ()):
        out["faults"] = [{k: v for k, v in dataclasses.asdict(f).items() if v is not None} for f in scenario.faults]
    return out


def run_metadata(cfg, scenario, ticks: int, *, seed: int | None = None, layout: str | None = None) -> dict[str, str]:
    """The ``fcp_gait_ros`` metadata entries of a launcher run (strings)."""
    dt = cfg.sim.control_dt_s
    out = {
        "scenario": scenario.name,
        "scenario_source": str(scenario.source),
        "scenario_resolved": json.dumps(scenario_to_dict(scenario), sort_keys=True),
        "parameters": json.dumps(flatten(cfg), sort_keys=True),
        "parameters_format": PARAMETERS_FORMAT,
        "ticks": str(int(ticks)),
        "duration_s": repr(ticks * dt),
        "control_dt_s": repr(dt),
        "segments": str(cfg.robot.segments),
        # what the trajectory depends on besides the code: resim names a difference
        "trajectory_environment": json.dumps(trajectory_environment(), sort_keys=True),
    }
    if seed is not None:
        out["seed"] = str(int(seed))
    if layout is not None:
        out["layout"] = layout
    source = Path(str(scenario.source))
    if source.is_file():
        out["scenario_file"] = source.name
    return out


def scenario_attachment(scenario) -> list[Attachment]:
    source = Path(str(scenario.source))
    return [Attachment.from_file(source)] if source.is_file() else []


def recorder_nice() -> int:
    """CPU priority decrease of the launcher's recorder process: :data:`RECORDER_NICE`, or
    ``$FCP_BAG_RECORDER_NICE`` (0 = the graph's priority)."""
    try:
        return int(os.environ.get("FCP_BAG_RECORDER_NICE", RECORDER_NICE))
    except ValueError:
        return RECORDER_NICE


def recorder_cli_args(cfg, scenario, ticks: int, *, seed: int | None, layout: str,
                      summary_file: Path | None) -> list[str]:
    """Arguments for ``fcp-bag record`` (after the output path) carrying the run metadata
    (the launcher passes ``--scenario FILE`` itself, which attaches the scenario file),
    the summary file to store at the end and the recorder's CPU priority (``--nice``)."""
    meta = run_metadata(cfg, scenario, ticks, seed=seed, layout=layout)
    args = ["--meta", *[f"{k}={v}" for k, v in meta.items()], "--nice", str(recorder_nice())]
    if summary_file is not None:
        args += ["--summary-file", str(summary_file)]
    return args


def recorder_kwargs(cfg, scenario, ticks: int, *, seed: int | None, layout: str,
                    summary_file: Path | None) -> dict[str, Any]:
    """Keyword arguments for an in-process :class:`~fcp_gait_ros.bag.recorder.Recorder`."""
    return {"metadata": run_metadata(cfg, scenario, ticks, seed=seed, layout=layout),
            "attachments": scenario_attachment(scenario),
            "summary_file": None if summary_file is None else str(summary_file)}
