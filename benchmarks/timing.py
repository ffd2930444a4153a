"""The one timing helper of the benchmark scripts (run as ``python benchmarks/bench_X.py``, so this folder is
on ``sys.path``): wall and CPU seconds of repeated calls, and CPU seconds of whole child processes."""

from __future__ import annotations

import resource
import statistics
import time
from dataclasses import dataclass
from typing import Any, Callable


@dataclass
class Measured:
    """Seconds of ``repeat`` calls: median and best wall time, median and best CPU time of this process
    (user + sys, all threads), and the last call's result."""

    wall: float
    wall_min: float
    cpu: float
    cpu_min: float
    result: Any = None


def measure(fn: Callable[[], Any], repeat: int = 3, warmup: int = 0) -> Measured:
    """Call ``fn`` ``warmup`` times untimed, then ``repeat`` times timed."""
    for _ in range(warmup):
        fn()
    walls, cpus, out = [], [], None
    for _ in range(max(1, repeat)):
        c, w = time.process_time(), time.perf_counter()
        out = fn()
        cpus.append(time.process_time() - c)
        walls.append(time.perf_counter() - w)
    return Measured(statistics.median(walls), min(walls), statistics.median(cpus), min(cpus), out)


def children_cpu() -> float:
    """CPU seconds (user + sys) used so far by finished child processes (subtract two readings)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime
