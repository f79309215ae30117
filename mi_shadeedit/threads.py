"""numpy's BLAS threads: one, in a process that edits.

The product's numpy work is on small arrays (``(N, 3)`` by ``(3, 3)``, lattices of a few
thousand samples): OpenBLAS threads gain nothing there, and after each call they spin,
waiting for the next, on a core that Dr.Jit's kernels and the browser need. On this 2-core
machine a move of the editor took 13.6-15.5 ms with numpy's default two BLAS threads and
10.4-13.2 ms with one (BENCHMARKS.md).

A :class:`~mi_shadeedit.session.Session` applies it when it is made (threadpoolctl, to the
BLAS libraries loaded then: numpy's own). ``MI_SHADEEDIT_BLAS_THREADS`` sets another count,
or ``keep`` leaves the threads as they are.
"""

from __future__ import annotations

import os

from .errors import ShadeEditError

#: The environment variable that sets the count (or ``keep``).
ENV = "MI_SHADEEDIT_BLAS_THREADS"

_applied: int | None = None


def blas_threads() -> int | None:
    """The count asked for: :data:`ENV`, default 1; None for ``keep``."""
    value = os.environ.get(ENV, "1").strip().lower()
    if value == "keep":
        return None
    try:
        count = int(value)
    except ValueError:
        count = 0
    if count < 1:
        raise ShadeEditError(f"{ENV} must be a thread count (1, 2, ...) or 'keep',"
                             f" got {os.environ.get(ENV)!r}")
    return count


def limit_blas() -> None:
    """Limit the loaded BLAS libraries to :func:`blas_threads` threads (once a count)."""
    global _applied
    count = blas_threads()
    if count is None or count == _applied:
        return
    from threadpoolctl import threadpool_limits

    threadpool_limits(count, user_api="blas")
    _applied = count
