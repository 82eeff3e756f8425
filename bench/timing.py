"""Shared timing helpers of the benchmark scripts (run as ``python bench/<script>.py``, which
puts this folder on ``sys.path``)."""
from __future__ import annotations

import json
import time

import numpy as np


def _median_of(clock, fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = clock()
        fn()
        times.append(clock() - t)
    return float(np.median(times))


def median_time(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` over ``repeat`` calls, in seconds."""
    return _median_of(time.perf_counter, fn, repeat)


def reference_workload() -> None:
    """A fixed numpy workload (100 products of 200x200 matrices) that every benchmark times in
    the same run, so figures can be given as ratios on this noisy machine."""
    a = np.random.default_rng(0).random((200, 200))
    for _ in range(100):
        a = a @ a
        a /= np.abs(a).max()


def median_cpu_time(fn, repeat: int) -> float:
    """Median CPU time of this process (all its threads) over ``repeat`` calls of ``fn()``, in
    seconds: less sensitive than wall time to other jobs on a shared machine."""
    return _median_of(time.process_time, fn, repeat)


def write_json(path: str | None, figures: dict) -> None:
    """Write a benchmark's figures to ``path`` as indented JSON (the ``--json`` option of every
    script); nothing when ``path`` is None."""
    if path:
        with open(path, "w") as fh:
            json.dump(figures, fh, indent=1)
