"""The machine description stored with every result: CPU, cores, threads, variant, LLVM."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path
from typing import Any


def _cpuinfo() -> tuple[str, int | None]:
    """CPU model name and physical core count from /proc/cpuinfo (Linux)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine(), None
    model, cores, phys, core = "", set(), None, None
    for line in text.splitlines():
        key, _, value = (s.strip() for s in line.partition(":"))
        if key == "model name" and not model:
            model = value
        elif key == "physical id":
            phys = value
        elif key == "core id":
            core = value
        elif not key and core is not None:
            cores.add((phys, core))
            phys = core = None
    if core is not None:
        cores.add((phys, core))
    return model or platform.processor(), len(cores) or None


def _mem_total_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return None


def _git_commit() -> str | None:
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root, capture_output=True, text=True,
        ).stdout.strip()
    except OSError:
        return None
    return f"{head}{'+dirty' if dirty else ''}" if head else None


def describe() -> dict[str, Any]:
    """CPU model, physical cores, hardware threads, Dr.Jit threads, variant, LLVM and versions.

    Call after a variant is active (``mi_shadeedit.register()``).
    """
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    model, cores = _cpuinfo()
    flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    variant = mi.variant()
    llvm = None
    if variant and variant.startswith("llvm_"):
        llvm = ".".join(map(str, dr.detail.llvm_version()))
    return {
        "cpu": model,
        "cores": cores,
        "threads": os.cpu_count(),
        "drjit_threads": dr.thread_count(),
        "virtualised": " hypervisor" in flags,
        "simd": next((x for x in ("avx512f", "avx2", "sse4_2", "neon") if f" {x}" in flags), None),
        "memory_gib": _mem_total_gib(),
        "variant": variant,
        "llvm": llvm,
        "libllvm": os.environ.get("DRJIT_LIBLLVM_PATH"),
        "mitsuba": mi.__version__,
        "drjit": dr.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "os": platform.platform(),
        "commit": _git_commit(),
    }
