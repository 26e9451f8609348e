"""The machine a run was made on, as far as a trajectory can depend on it.

Trajectories are bit-identical on x86-64 CPUs with AVX2 and FMA for the same code and
pinned wheels (docs/determinism.md): glibc's libm picks FMA variants of exp, sin, cos,
atan2, pow, ... by these flags, so they are recorded with the CPU model and the versions
of the interpreter, numpy and PyBullet.  :func:`trajectory_environment` is what a
comparison of two runs needs; :func:`machine_info` adds what a results page states.
"""
from __future__ import annotations

import os
import platform
from importlib import metadata
from pathlib import Path

__all__ = ["CODE_PATH_FLAGS", "cpu_model_and_flags", "trajectory_environment", "machine_info",
           "environment_differences"]

#: CPU flags (/proc/cpuinfo) that select code paths of the libraries a trajectory uses.
CODE_PATH_FLAGS = ("avx2", "fma")


def cpu_model_and_flags() -> tuple[str, set[str]]:
    """The CPU's model name and flags (Linux; elsewhere what ``platform`` knows)."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
    except OSError:
        pass
    return model, flags


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def trajectory_environment() -> dict:
    """What a trajectory depends on besides the code: interpreter, wheels, CPU."""
    model, flags = cpu_model_and_flags()
    return {"python": platform.python_version(), "numpy": _version("numpy"), "pybullet": _version("pybullet"),
            "machine": platform.machine(), "cpu": model, "cpu_flags": [f for f in CODE_PATH_FLAGS if f in flags]}


def machine_info() -> dict:
    """The trajectory environment plus the machine's size and OS, for a page that states it."""
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 1024 / 1024, 1)
    except (OSError, ValueError):
        pass
    return {**trajectory_environment(), "cores": os.cpu_count(), "memory_gib": mem, "os": platform.platform()}


def environment_differences(recorded: dict, here: dict | None = None) -> dict:
    """``{key: (recorded, here)}`` for every entry of ``recorded`` that differs here."""
    here = trajectory_environment() if here is None else here
    return {k: (v, here.get(k)) for k, v in recorded.items() if here.get(k) != v}
