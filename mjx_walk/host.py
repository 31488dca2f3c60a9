"""What machine this is, in words, for result files: every number names its machine."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``) with its x86 family and model numbers, e.g.
    ``"AMD EPYC (family 26, model 2)"``: a virtual machine's name is often only the vendor's
    line, and two 2-core machines both called "AMD EPYC" ran the CPU runner at 17x and 39x real
    time. Where ``/proc/cpuinfo`` is not readable, what :mod:`platform` says."""
    try:
        info: dict[str, str] = {}
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, val = line.partition(":")
            key = key.strip()
            if not key and info:
                break  # the first processor's block is enough
            info.setdefault(key, val.strip())
        if "model name" in info:
            name = info["model name"]
            if "cpu family" in info and "model" in info:
                name += f" (family {info['cpu family']}, model {info['model']})"
            return name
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
