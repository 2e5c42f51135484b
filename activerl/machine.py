"""What a result was computed on: the CPU, the numeric libraries and XLA's flags.

XLA compiles for the host CPU (an AVX-512 Xeon and an AVX2 EPYC sum floats in different orders)
and its threading flags change summation order too, so the same seed reproduces bit for bit only
on the same kind of machine with the same flags. Runs and behaviour-policy training record this
at every start and resume, so a number that moved between machines can be traced.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
from pathlib import Path

# Distributions whose versions can change a float (jaxlib holds XLA; mujoco simulates).
_PACKAGES = ("activerl", "jax", "jaxlib", "mujoco", "numpy")


def cpu_model(cpuinfo: str | os.PathLike = "/proc/cpuinfo") -> str:
    """The CPU's model name ("unknown" where the system does not say)."""
    try:
        for line in Path(cpuinfo).read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def usable_cpus() -> int | None:
    """The cores this process may run on (its affinity), where the platform says."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count()


def machine_record() -> dict:
    """One JSON-ready description of this process's machine and numeric stack."""
    return {
        "time": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        # XLA's CPU results depend on how many cores the process may use (taskset): the same seed
        # and flags give other floats on 1 core than on 2 (docs/findings.md, "Core count and CPU
        # kind"; benchmarks/core_count_determinism.py).
        "cpus_usable": usable_cpus(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        **{package: _version(package) for package in _PACKAGES},
    }
