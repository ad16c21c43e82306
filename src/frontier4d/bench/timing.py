"""What every benchmark shares: the machine it ran on and median timings."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import numpy as np


def machine_info() -> dict:
    """Python version, CPU count and processor of this machine (every benchmark's ``machine``)."""
    return {
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
    }


def median_ms(fn: Callable[[], object], repeats: int, *, warm_up: bool = False) -> tuple[float, float]:
    """Median wall-clock and process-CPU milliseconds of ``repeats`` calls of ``fn()`` (CPU time is robust
    to a shared, loaded machine; every kernel here is single-threaded); ``warm_up``: one untimed call
    first (compilation, caches)."""
    if warm_up:
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    return float(np.median(wall)), float(np.median(cpu))
