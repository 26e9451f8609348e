"""Success criteria of a run, and the per-cell aggregate of a campaign.

* :func:`failed_criteria`: the names of the criteria a run's summary misses (none: success);
* :func:`wilson_interval`: the Wilson score interval of a success rate (Wilson 1927; the
  interval Newcombe 1998 recommends for small n: it stays inside [0, 1] and is not
  degenerate at 0 or n successes, unlike the normal approximation);
* :func:`aggregate`: per cell n, successes, rate, interval, the criteria that failed, and
  median / p10 / p90 of each metric;
* :func:`capability`: the family's capability curve, success rate against its axis, the
  runs of every cell with the same axis value pooled (per value of its series).
"""
from __future__ import annotations

import json
import math
import re
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from fcp_gait_ros.campaign.family import Success
from fcp_gait_ros.campaign.plan import Plan

__all__ = ["Z95", "wilson_interval", "failed_criteria", "phase_kind", "metric_value", "quantiles", "aggregate",
           "capability"]

#: The two-sided 95 % quantile of the standard normal distribution.
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """The Wilson score interval (lower, upper) of ``successes`` in ``n``; None for n = 0."""
    if n <= 0:
        return None
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in 0..{n}, got {successes}")
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    lower = 0.0 if successes == 0 else max(0.0, centre - half)     # exact at the ends (no rounding
    upper = 1.0 if successes == n else min(1.0, centre + half)     # past the rate itself)
    return (lower, upper)


def failed_criteria(summary: Mapping[str, Any], success: Success, equal_to_direct: bool | None = None) -> list[str]:
    """The criteria of ``success`` that the run ``summary`` misses, by name.
    ``equal_to_direct``: the run's comparison with the direct layout (None: not compared)."""
    failed = []
    if success.not_fallen and summary.get("fallen"):
        failed.append("not_fallen")
    if success.all_on_top and summary.get("all_on_top_at_s") is None:
        failed.append("all_on_top")
    if success.all_past and summary.get("all_past_at_s") is None:
        failed.append("all_past")
    if success.forward_m_min is not None and not summary["forward_m"] >= success.forward_m_min:
        failed.append("forward_m_min")
    if (success.abs_heading_change_deg_max is not None
            and not abs(summary["heading_change_deg"]) <= success.abs_heading_change_deg_max):
        failed.append("abs_heading_change_deg_max")
    if success.abs_lateral_m_max is not None and not abs(summary["lateral_m"]) <= success.abs_lateral_m_max:
        failed.append("abs_lateral_m_max")
    if success.equal_to_direct and equal_to_direct is not True:
        failed.append("equal_to_direct")
    if success.rejoin_wall_s_max is not None:
        for f in summary.get("faults") or []:
            if f.get("fault") == "kill" and str(f.get("node", "")).startswith("leg_"):
                back = f.get("wall_out_s")
                if back is None or not back <= success.rejoin_wall_s_max:
                    failed.append("rejoin_wall_s_max")
    if success.bag_lost_s_max is not None:
        for bag in summary.get("recovered_bags") or []:
            lost = bag.get("lost_s")
            if lost is None or not lost <= success.bag_lost_s_max:
                failed.append("bag_lost_s_max")
    phases = summary.get("phases") or []
    for crit in success.phases:
        name = f"phases[{crit.index}]"
        if crit.index >= len(phases):
            failed.append(f"{name}.missing")
            continue
        failed.extend(f"{name}.{b}" for b in _missed_bounds(phases[crit.index], crit))
    for j, crit in enumerate(success.commands):
        for i, phase in enumerate(phases):
            if _is_kind(phase, phases[i - 1] if i else None, crit):
                failed.extend(f"commands[{j}].{b}" for b in _missed_bounds(phase, crit))
    return list(dict.fromkeys(failed))


def phase_kind(phase: Mapping[str, Any] | None) -> str | None:
    """forward, left, right, stop, or twist (a timed Twist)."""
    if phase is None:
        return None
    command = str(phase.get("command", ""))
    return "twist" if command.startswith("twist:") else command


def _matches(phase: Mapping[str, Any] | None, kind: str) -> bool:
    """turn: left, right or a turning Twist; twist_turn / twist_straight: a Twist with /
    without a turn rate."""
    k = phase_kind(phase)
    turning = k == "twist" and abs(phase.get("heading_ref_change_deg") or 0.0) > 0.0
    if kind == "turn":
        return k in ("left", "right") or turning
    if kind in ("twist_turn", "twist_straight"):
        return k == "twist" and turning == (kind == "twist_turn")
    return k == kind


def _is_kind(phase, before, crit) -> bool:
    if not _matches(phase, crit.command):
        return False
    if crit.after is not None and not _matches(before, crit.after):
        return False
    t1 = phase.get("t1_s")
    return t1 is None or t1 - phase["t0_s"] >= crit.min_duration_s - 1e-9


#: bound name -> (phase value, transform, is a minimum)
_BOUNDS = {
    "forward_m_min": ("forward_m", None, True), "forward_m_max": ("forward_m", None, False),
    "heading_change_deg_min": ("heading_change_deg", None, True),
    "heading_change_deg_max": ("heading_change_deg", None, False),
    "abs_heading_change_deg_max": ("heading_change_deg", abs, False),
    "heading_error_late_deg_max": ("heading_error_late_max_deg", abs, False),
    "heading_error_rms_deg_max": ("heading_error_rms_deg", None, False),
    "turn_ratio_min": ("turn_ratio", None, True), "turn_ratio_max": ("turn_ratio", None, False),
    "speed_ratio_min": ("speed_ratio", None, True), "speed_ratio_max": ("speed_ratio", None, False),
    "stop_travel_m_max": ("stop_travel_m", None, False), "stop_turn_deg_max": ("stop_turn_deg", None, False),
    "stop_rest_after_s_max": ("stop_rest_after_s", None, False),
}


def _missed_bounds(phase: Mapping[str, Any], crit) -> list[str]:
    """The bounds of ``crit`` that ``phase`` misses (a value the phase lacks misses)."""
    missed = []
    for bound, (key, transform, is_min) in _BOUNDS.items():
        limit = getattr(crit, bound, None)
        if limit is None:
            continue
        value = phase.get(key)
        if value is None:
            missed.append(bound)
            continue
        value = transform(value) if transform else value
        if not (value >= limit if is_min else value <= limit):
            missed.append(bound)
    return missed


_LIST = re.compile(r"^(\w+)\[(\d+)\]\.(\w+)$")


def metric_value(summary: Mapping[str, Any], name: str) -> float | None:
    """A metric of a summary (``forward_m``, ``relay_error_m.median``,
    ``phases[1].heading_change_deg``, ``faults[0].wall_out_s``); None where the run has none
    (a stairs time never reached, a phase never started, a fault report a layout lacks)."""
    m = _LIST.match(name)
    if m:
        entries = summary.get(m.group(1)) or []
        i = int(m.group(2))
        value = entries[i].get(m.group(3)) if i < len(entries) and isinstance(entries[i], Mapping) else None
    else:
        value: Any = summary
        for part in name.split("."):
            value = value.get(part) if isinstance(value, Mapping) else None
    if value is None or isinstance(value, bool):
        return None
    return float(value)


def quantiles(values: Iterable[float]) -> dict:
    """median, p10, p90 (linear interpolation, as numpy.percentile) and n of ``values``."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"median": None, "p10": None, "p90": None, "n": 0}
    p10, median, p90 = np.percentile(a, [10, 50, 90])
    return {"median": float(median), "p10": float(p10), "p90": float(p90), "n": int(a.size)}


def _record_failed(record: Mapping[str, Any], success: Success) -> list[str]:
    """The criteria a finished run's record misses (its summary and its comparison with
    direct): how the cells and the capability curve both judge a run."""
    return failed_criteria(record["summary"], success, record.get("equal_to_direct"))


def aggregate(plan: Plan, records: Mapping[str, Mapping[str, Any]]) -> list[dict]:
    """One entry per cell of ``plan`` from the results ``records`` (run_id -> record);
    success is evaluated with the plan's criteria (so a changed criterion applies to old
    runs too).  Runs not yet done count in ``missing``; runs that raised in ``errors``
    (neither counts in n)."""
    success = plan.family.success
    out = []
    for cell in plan.cells:
        done, errors, missing = [], 0, 0
        for spec in cell.runs:
            rec = records.get(spec.run_id)
            if rec is None:
                missing += 1
            elif rec.get("status") == "ok":
                done.append(rec)
            else:
                errors += 1
        summaries = [rec["summary"] for rec in done]
        compared = [rec.get("equal_to_direct") for rec in done]
        fails = [_record_failed(rec, success) for rec in done]
        n, k = len(done), sum(1 for f in fails if not f)
        interval = wilson_interval(k, n)
        counts = Counter(name for f in fails for name in f)
        out.append({
            "cell": cell.values, "label": cell.label, "planned": len(cell.runs),
            "n": n, "successes": k, "success_rate": (k / n) if n else None,
            "wilson95": list(interval) if interval else None,
            "errors": errors, "missing": missing,
            "failed_criteria": dict(sorted(counts.items())),
            "metrics": {name: quantiles(metric_value(s, name) for s in summaries)
                        for name in plan.family.metrics},
            "equal_to_direct": {"equal": sum(1 for eq in compared if eq is True),
                                "compared": sum(1 for eq in compared if eq is not None)},
        })
    return out


def capability(plan: Plan, records: Mapping[str, Mapping[str, Any]]) -> dict | None:
    """The capability curve of the family (None if it has no ``capability`` axis): one
    point per (series value, axis value), pooling every run of the plan with those values
    -- the cells of the other grid keys, the ensemble members and the repeats -- with the
    success rate (the family's criteria, evaluated as in :func:`aggregate`) and its
    Wilson 95 % interval.  Points in the order of the series' values, then ascending axis
    value; ``cells``: how many grid cells a point pools."""
    cap = plan.family.capability
    if cap is None:
        return None
    success = plan.family.success
    points: dict[tuple[str, float], dict] = {}
    cells: dict[tuple[str, float], set] = {}
    for spec in plan.runs:
        values = {**spec.cell, **spec.ensemble}
        x = values[cap.axis]
        s = values[cap.series] if cap.series is not None else None
        key = (json.dumps(s, sort_keys=True), x)
        p = points.setdefault(key, {"x": x, "series": s, "planned": 0, "n": 0, "successes": 0,
                                    "errors": 0, "missing": 0})
        cells.setdefault(key, set()).add(json.dumps(spec.cell, sort_keys=True))
        p["planned"] += 1
        rec = records.get(spec.run_id)
        if rec is None:
            p["missing"] += 1
        elif rec.get("status") == "ok":
            p["n"] += 1
            if not _record_failed(rec, success):
                p["successes"] += 1
        else:
            p["errors"] += 1
    order = list(dict.fromkeys(k[0] for k in points))        # the series in the plan's order
    out = []
    for key in sorted(points, key=lambda k: (order.index(k[0]), k[1])):
        p = points[key]
        interval = wilson_interval(p["successes"], p["n"])
        out.append({**p, "cells": len(cells[key]),
                    "success_rate": p["successes"] / p["n"] if p["n"] else None,
                    "wilson95": list(interval) if interval else None})
    pooled = [k for k in plan.family.grid if k not in (cap.axis, cap.series)]
    pooled += [k for k in plan.family.ensemble if k != cap.series]
    return {"axis": cap.axis, "label": cap.label or cap.axis, "series": cap.series,
            "series_label": cap.series_label or cap.series, "pooled": pooled, "points": out}
