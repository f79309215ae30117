"""Counting the kernels Dr.Jit compiles: a new value must never compile a new kernel.

Dr.Jit compiles a kernel per distinct piece of traced code; a Python float that reaches a
kernel becomes a literal of it and recompiles on every change. :class:`KernelLog` tells which
launches were compiled and which came from the caches; tests and benchmarks use it.
"""

from __future__ import annotations

import drjit as dr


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

    def __repr__(self) -> str:
        return (f"KernelLog(launches={self.launches}, compiled={self.compiled},"
                f" disk_hits={self.disk_hits})")
