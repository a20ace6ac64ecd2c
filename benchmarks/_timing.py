"""Shared by the benchmark scripts: median wall time of a callable; a fresh torch.compile cache."""

import atexit
import os
import shutil
import statistics
import tempfile
import time


def median_time(fn, repeats, between=None):
    """Median over ``repeats`` timed calls of ``fn()``, after one untimed warm-up call; each call after an untimed
    ``between()`` where given (back to back otherwise)."""
    fn()
    times = []
    for _ in range(repeats):
        if between is not None:
            between()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def fresh_compile_cache() -> None:
    """Point torch.compile's on-disk caches (inductor's FX graph cache, the AOTAutograd cache) at a new temporary
    directory, removed at exit, unless ``TORCHINDUCTOR_CACHE_DIR`` is set. They key a graph by the traced code, not
    by the torchlie build whose ops it calls, so a graph traced through an earlier build's autograd kernels (other
    ops in its forward or backward) would be timed instead of this build's."""
    if os.environ.get("TORCHINDUCTOR_CACHE_DIR"):
        return
    d = tempfile.mkdtemp(prefix="torchlie-bench-inductor-")
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = d
    atexit.register(shutil.rmtree, d, ignore_errors=True)
