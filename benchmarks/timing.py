"""Timing that waits for Dr.Jit's lazy work, medians, and counting compiled kernels."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import drjit as dr


def sync(*values: Any) -> None:
    """Evaluate ``values`` and wait until every queued kernel has finished."""
    if values:
        dr.eval(*values)
    dr.sync_thread()


def median(xs: Sequence[float]) -> float:
    """Median of ``xs`` (NaN for an empty sequence)."""
    return statistics.median(xs) if xs else float("nan")


def clock_ms(fn: Callable[[], Any]) -> float:
    """Wall time of one call of ``fn`` in milliseconds (``fn`` must synchronise itself)."""
    start = time.perf_counter()
    fn()
    return (time.perf_counter() - start) * 1e3


def interleaved(
    fns: Sequence[Callable[[int], Any]], repeats: int, warmup: int = 1
) -> list[list[float]]:
    """Time several functions in turn, ``repeats`` times each, in milliseconds.

    Interleaving (a, b, a, b, ...) rather than (a, a, ..., b, b, ...) spreads the drift of a
    noisy, shared machine evenly over a measurement and its baseline. Each function gets the
    run index (warm-up runs count from ``-warmup``) and must synchronise itself.
    """
    for i in range(-warmup, 0):
        for fn in fns:
            fn(i)
    runs: list[list[float]] = [[] for _ in fns]
    for i in range(repeats):
        for out, fn in zip(runs, fns, strict=True):
            out.append(clock_ms(lambda fn=fn, i=i: fn(i)))
    return runs


class KernelLog:
    """Count the kernels Dr.Jit launches inside a ``with`` block, by how they were obtained.

    A kernel is *compiled* when it was neither in the in-memory cache nor in the on-disk
    kernel cache (drjit 1.5 history entries: ``cache_hit == 0`` and ``cache_disk == 0``).
    Only entries of type ``KernelType.JIT`` carry these fields; memsets and host functions
    are not kernels that compile.

    Examples
    --------
    >>> with KernelLog() as log:
    ...     dr.eval(some_array + 1)
    >>> log.compiled, log.launches
    """

    def __init__(self) -> None:
        self.entries: list[dict] = []
        self._previous = False

    def __enter__(self) -> KernelLog:
        dr.sync_thread()
        self._previous = dr.flag(dr.JitFlag.KernelHistory)
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history()  # drain whatever came before
        return self

    def __exit__(self, *exc) -> None:
        dr.sync_thread()
        self.entries = [
            {k: v for k, v in e.items() if k != "ir"}
            for e in dr.kernel_history()
            if e["type"] == dr.KernelType.JIT
        ]
        dr.set_flag(dr.JitFlag.KernelHistory, self._previous)

    @property
    def launches(self) -> int:
        """Kernels launched (compiled or cached)."""
        return len(self.entries)

    @property
    def compiled(self) -> int:
        """Kernels compiled from scratch: neither a memory nor a disk cache hit."""
        return sum(1 for e in self.entries if not e["cache_hit"] and not e["cache_disk"])

    @property
    def disk_hits(self) -> int:
        """Kernels loaded from the on-disk cache."""
        return sum(1 for e in self.entries if e["cache_disk"])

    @property
    def memory_hits(self) -> int:
        """Kernels found in the in-memory cache."""
        return sum(1 for e in self.entries if e["cache_hit"] and not e["cache_disk"])

    def summary(self) -> dict[str, int]:
        return {
            "launches": self.launches,
            "compiled": self.compiled,
            "disk_hits": self.disk_hits,
            "memory_hits": self.memory_hits,
        }
