"""What machine this is, in words, for result files: every number names its machine."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), e.g. ``"Intel(R) Xeon(R) Processor"``; where
    that is not readable, what :mod:`platform` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cpu_description() -> str:
    """``"<model>, <n> cores"`` of this host."""
    return f"{cpu_model()}, {os.cpu_count()} cores"


def device_description() -> str:
    """JAX's first device as ``platform:kind`` (``gpu:NVIDIA H100 80GB HBM3``, ``cpu:cpu``)."""
    import jax

    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', '')}"
