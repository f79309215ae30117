"""Timing that waits for Dr.Jit's lazy work, medians; kernel counting is mi_shadeedit's."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import drjit as dr

from mi_shadeedit.kernels import KernelLog

__all__ = ["KernelLog", "clock_ms", "interleaved", "median", "sync"]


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
