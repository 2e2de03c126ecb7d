"""Benchmark and soak scripts (run as modules: ``python -m benchmarks.<name>``); not part of the test suite."""

from __future__ import annotations

import platform
from pathlib import Path

__all__ = ["cpu_model"]


def cpu_model() -> str:
    """The CPU's model name (Linux: ``/proc/cpuinfo``), else what :mod:`platform` knows (often only the architecture).

    Benchmark numbers differ 2–3× between the CPUs these scripts run on, so every report names the CPU.
    """
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
