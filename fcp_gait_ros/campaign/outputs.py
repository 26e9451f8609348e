"""What a campaign writes next to its results file: ``cells.json`` (the aggregate),
``cells.md`` (a Markdown table), ``success.png`` (success rate against the first
varied key with Wilson 95 % intervals as error bars; one line per value of the other
varied keys) and, for a family with a ``capability`` axis, ``capability.png`` (success
rate against that axis, the cells with the same axis value pooled; successes/runs at
each point).  Matplotlib with the Agg backend.
"""
from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fcp_gait_ros.campaign.plan import Plan, cell_label  # noqa: E402
from fcp_gait_ros.campaign.stats import aggregate, capability  # noqa: E402
from fcp_gait_ros.sim.machine import machine_info  # noqa: E402

__all__ = ["campaign_aggregate", "write_outputs", "cells_markdown", "success_figure",
           "figure_series", "capability_markdown", "capability_series", "capability_figure",
           "write_capability_figure", "capability_pooled_text"]


def campaign_aggregate(plan: Plan, records: dict, *, command: Sequence[str] | None = None,
                       wall_time_s: float | None = None, executor: str | None = None) -> dict:
    """The content of cells.json."""
    cells = aggregate(plan, records)
    done = [records[r.run_id] for r in plan.runs if r.run_id in records]
    walls = [rec["summary"]["wall_time_s"] for rec in done if rec.get("status") == "ok"]
    sims = [rec["summary"]["sim_time_s"] for rec in done if rec.get("status") == "ok"]
    fam = plan.family
    return {
        "family": fam.name, "description": fam.description, "source": fam.source,
        "params": dict(fam.params), "varied": fam.varied, "ensemble": {k: v for k, v in fam.ensemble.items()},
        "repeats": len({r.seed for r in plan.runs}), "seeds": sorted({r.seed for r in plan.runs}),
        "seed_key": plan.seed_key,
        "layout": plan.layout, "compare_direct": plan.compare_direct, "record": fam.record,
        "success": fam.success.model_dump(exclude_none=True),
        "metrics": list(fam.metrics),
        "runs": {"planned": len(plan.runs), "done": sum(1 for r in done if r.get("status") == "ok"),
                 "errors": sum(1 for r in done if r.get("status") != "ok"),
                 "missing": len(plan.runs) - len(done)},
        "cost": {"sim_s": round(sum(sims), 3), "run_wall_s": round(sum(walls), 3),
                 "run_wall_s_median": round(float(np.median(walls)), 3) if walls else None,
                 "rtf_per_run": round(sum(sims) / sum(walls), 3) if walls and sum(walls) > 0 else None,
                 "campaign_wall_s": None if wall_time_s is None else round(wall_time_s, 3),
                 "executor": executor},
        "machine": machine_info(),
        "command": " ".join(command) if command is not None else " ".join(["fcp-campaign", *sys.argv[1:]]),
        "cells": cells,
        "capability": capability(plan, records),
    }


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 1e-3 and value != 0 else f"{value:.{digits}f}".rstrip("0").rstrip(".")
    return str(value)


def cells_markdown(agg: dict) -> str:
    """The aggregate as a Markdown table (one row per cell)."""
    varied = agg["varied"]
    metrics = agg["metrics"]
    compared = any((c.get("equal_to_direct") or {}).get("compared") for c in agg["cells"])
    head = [*varied, "n", "successes", "success rate", "Wilson 95 %", "errors",
            *(["equal to direct"] if compared else []),
            *[f"{m} median [p10, p90]" for m in metrics], "failed criteria"]
    lines = [f"# Campaign `{agg['family']}`", ""]
    if agg["description"]:
        lines += [agg["description"], ""]
    crit = {k: v for k, v in agg["success"].items() if v not in (None, False, [])}
    ens = ", ".join(f"{k} in {v}" for k, v in agg["ensemble"].items())
    lines += [f"Success: {json.dumps(crit)}. Repeats per cell: {agg['repeats']} perturbed "
              f"(`{agg['seed_key']}` = {agg['seeds'][0]}..{agg['seeds'][-1]})"
              + (f", pooled over {ens}" if ens else "") + ".", ""]
    r = agg["runs"]
    lines += [f"Runs: {r['done']} done of {r['planned']} planned, {r['errors']} errors, {r['missing']} missing"
              + (f"; layout {agg['layout']} (fcp-launch)" if agg.get("layout", "direct") != "direct" else "")
              + (", each compared with the direct layout's trajectory" if agg.get("compare_direct") else "")
              + (", recording a bag" if agg.get("record") else "") + ".", ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cell in agg["cells"]:
        rate = "–" if cell["success_rate"] is None else f"{cell['success_rate']:.0%}"
        ci = "–" if cell["wilson95"] is None else f"[{cell['wilson95'][0]:.2f}, {cell['wilson95'][1]:.2f}]"
        row = [*(_fmt(cell["cell"][k]) for k in varied), str(cell["n"]), str(cell["successes"]), rate, ci,
               str(cell["errors"])]
        if compared:
            eq = cell.get("equal_to_direct") or {}
            row.append(f"{eq.get('equal', 0)}/{eq.get('compared', 0)}")
        for m in metrics:
            q = cell["metrics"][m]
            row.append("–" if q["median"] is None else
                       f"{_fmt(q['median'])} [{_fmt(q['p10'])}, {_fmt(q['p90'])}]"
                       + (f" (n={q['n']})" if q["n"] != cell["n"] else ""))
        row.append(", ".join(f"{k} ×{v}" for k, v in cell["failed_criteria"].items()) or "–")
        lines.append("| " + " | ".join(row) + " |")
    if agg.get("capability"):
        cap = agg["capability"]
        lines += ["", f"Capability: success rate against {cap['label']} (`{cap['axis']}`), "
                  + capability_pooled_text(cap) + ":", "", *capability_markdown(agg)]
    m, c = agg["machine"], agg["cost"]
    lines += ["", f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}. "
              f"Command: `{agg['command']}`.",
              f"Cost: {c['sim_s']:g} s simulated in {c['run_wall_s']:g} s of run time "
              f"(median {_fmt(c['run_wall_s_median'])} s per run)"
              + (f"; campaign wall time {c['campaign_wall_s']:g} s on {c['executor']}" if c["campaign_wall_s"] else "")
              + ".", ""]
    return "\n".join(lines)


def figure_series(agg: dict) -> dict:
    """The data of the success figure: x key and values, and per line (label) the success
    rates with their Wilson intervals.  Cells without a finished run are left out."""
    varied = agg["varied"]
    x_key = varied[0] if varied else None
    series: dict[str, dict] = {}
    for cell in agg["cells"]:
        if cell["n"] == 0:
            continue
        rest = {k: cell["cell"][k] for k in varied[1:]}
        label = cell_label(rest) if rest else ("all cells" if varied else cell["label"])
        s = series.setdefault(label, {"x": [], "rate": [], "lo": [], "hi": [], "n": []})
        s["x"].append(cell["cell"][x_key] if x_key else cell["label"])
        s["rate"].append(cell["success_rate"])
        s["lo"].append(cell["wilson95"][0])
        s["hi"].append(cell["wilson95"][1])
        s["n"].append(cell["n"])
    return {"x_key": x_key, "series": series}


def _numeric(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)


def success_figure(agg: dict):
    """The success-rate figure (a matplotlib Figure; the caller saves and closes it)."""
    data = figure_series(agg)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=100)
    all_x = [x for s in data["series"].values() for x in s["x"]]
    numeric = _numeric(all_x)
    categories = list(dict.fromkeys(json.dumps(x) if isinstance(x, (list, dict)) else str(x) for x in all_x))
    count = max(1, len(data["series"]))
    span = (max(all_x) - min(all_x)) if numeric and len(set(all_x)) > 1 else 1.0
    for i, (label, s) in enumerate(data["series"].items()):
        shift = (i - (count - 1) / 2) * 0.012 * span if count > 1 else 0.0   # keep the bars apart
        if numeric:
            x = np.asarray(s["x"], dtype=float) + shift
        else:
            keys = [json.dumps(v) if isinstance(v, (list, dict)) else str(v) for v in s["x"]]
            x = np.asarray([categories.index(k) for k in keys], dtype=float) + shift / span * 0.5
        rate = np.asarray(s["rate"], dtype=float)
        err = np.clip(np.vstack([rate - np.asarray(s["lo"]), np.asarray(s["hi"]) - rate]), 0.0, None)
        ax.errorbar(x, rate, yerr=err, marker="o", capsize=4, label=label,
                    linestyle="-" if len(x) > 1 else "none")
    if not numeric:
        ax.set_xticks(range(len(categories)))
        ax.set_xticklabels(categories, rotation=20 if len(categories) > 4 else 0)
    ax.margins(x=0.08)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("success rate (Wilson 95 % interval)")
    ax.set_xlabel(data["x_key"] or "cell")
    n = sorted({n for s in data["series"].values() for n in s["n"]})
    ax.set_title(f"{agg['family']}: success rate, n = {n[0] if len(n) == 1 else n} per cell"
                 if n else f"{agg['family']}: no finished runs")
    if len(data["series"]) > 1:
        ax.legend(title=", ".join(agg["varied"][1:]), fontsize="small")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def capability_pooled_text(cap: dict) -> str:
    """What each point of the capability curve pools, in words."""
    pooled = ", ".join(f"`{k}`" for k in cap["pooled"])
    return ("each point pools the runs of every cell with that value"
            + (f" (over {pooled} and the repeats)" if pooled else " (over the repeats)"))


def capability_markdown(agg: dict) -> list[str]:
    """The capability curve as Markdown table lines: axis value, series value, successes/runs,
    rate, Wilson 95 % interval and the number of cells pooled, one row per point."""
    cap = agg["capability"]
    head = [cap["label"], *([cap["series_label"]] if cap["series"] else []), "successes/runs",
            "success rate", "Wilson 95 %", "cells pooled"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in cap["points"]:
        rate = "–" if p["success_rate"] is None else f"{p['success_rate']:.0%}"
        ci = "–" if p["wilson95"] is None else f"[{p['wilson95'][0]:.2f}, {p['wilson95'][1]:.2f}]"
        errors = p["errors"]
        runs = f"{p['successes']}/{p['n']}" + (f" ({errors} error{'s' if errors != 1 else ''})" if errors else "")
        row = [_fmt(p["x"]), *([_series_text(p["series"])] if cap["series"] else []), runs, rate, ci,
               str(p["cells"])]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _series_text(value: Any) -> str:
    return json.dumps(value) if isinstance(value, (list, dict)) else _fmt(value)


def capability_series(agg: dict) -> dict[str, dict]:
    """The lines of the capability figure: per series value (its text; "all" without a
    series) the axis values, rates, Wilson bounds, successes and runs of its points with at
    least one finished run."""
    cap = agg["capability"]
    out: dict[str, dict] = {}
    for p in cap["points"]:
        if p["n"] == 0:
            continue
        s = out.setdefault(_series_text(p["series"]) if cap["series"] else "all",
                           {"x": [], "rate": [], "lo": [], "hi": [], "k": [], "n": []})
        s["x"].append(p["x"])
        s["rate"].append(p["success_rate"])
        s["lo"].append(p["wilson95"][0])
        s["hi"].append(p["wilson95"][1])
        s["k"].append(p["successes"])
        s["n"].append(p["n"])
    return out


def capability_figure(agg: dict):
    """The capability figure (a matplotlib Figure; the caller saves and closes it): success
    rate against the family's capability axis with Wilson 95 % error bars, one line per
    series value, successes/runs written at each point."""
    cap = agg["capability"]
    series = capability_series(agg)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=100)
    all_x = sorted({x for s in series.values() for x in s["x"]})
    span = (all_x[-1] - all_x[0]) if len(all_x) > 1 else 1.0
    count = len(series)
    for i, (label, s) in enumerate(series.items()):
        shift = (i - (count - 1) / 2) * 0.015 * span if count > 1 else 0.0   # keep the bars apart
        x = np.asarray(s["x"], dtype=float) + shift
        rate = np.asarray(s["rate"], dtype=float)
        err = np.clip(np.vstack([rate - np.asarray(s["lo"]), np.asarray(s["hi"]) - rate]), 0.0, None)
        bars = ax.errorbar(x, rate, yerr=err, marker="o", capsize=4, label=label,
                           linestyle="-" if len(x) > 1 else "none")
        for xi, ri, k, n in zip(x, rate, s["k"], s["n"]):     # one text row per line: equal rates stay apart
            ax.annotate(f"{k}/{n}", (xi, ri), textcoords="offset points", xytext=(5, 4 - 10 * i),
                        fontsize="x-small", color=bars.lines[0].get_color())
    if all_x:
        ax.set_xticks(all_x)
        ax.set_xticklabels([_fmt(float(x)) for x in all_x])
    ax.margins(x=0.1)
    ax.set_ylim(-0.05, 1.1)
    ax.set_ylabel("success rate (Wilson 95 % interval)")
    ax.set_xlabel(cap["label"])
    ax.set_title(f"{agg['family']}: success rate against {cap['label']}" if series
                 else f"{agg['family']}: no finished runs", fontsize="medium")
    if cap["series"] and series:
        ax.legend(title=cap["series_label"], fontsize="small")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def write_capability_figure(agg: dict, path: Path) -> Path:
    """Save :func:`capability_figure` of ``agg`` (a family with a capability axis) to ``path``."""
    fig = capability_figure(agg)
    try:
        fig.savefig(path)
    finally:
        plt.close(fig)
    return Path(path)


def write_outputs(agg: dict, out_dir: Path) -> dict[str, Path]:
    """cells.json, cells.md, success.png and (with a capability axis) capability.png into
    ``out_dir``; their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "cells.json", "md": out_dir / "cells.md", "png": out_dir / "success.png"}
    paths["json"].write_text(json.dumps(agg, indent=2) + "\n")
    paths["md"].write_text(cells_markdown(agg))
    fig = success_figure(agg)
    try:
        fig.savefig(paths["png"])
    finally:
        plt.close(fig)
    if agg.get("capability"):
        paths["capability_png"] = write_capability_figure(agg, out_dir / "capability.png")
    return paths
