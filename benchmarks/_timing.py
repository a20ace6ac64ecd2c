"""Shared by the benchmark scripts: median wall time of a callable."""

import statistics
import time


def median_time(fn, repeats):
    """Median over ``repeats`` timed calls of ``fn()``, after one untimed warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)
