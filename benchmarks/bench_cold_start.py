"""Cold start: wall time of ``shadeedit demo`` with an empty kernel cache, then a warm one."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from .core import Config, Row, benchmark
from .timing import median

NAME = "cold start"
TARGET_SECOND_S = 3.0


def demo_command() -> list[str]:
    """The ``shadeedit`` console script of this environment (or ``python -m`` its module)."""
    script = Path(sys.executable).with_name("shadeedit")
    if script.is_file():
        return [str(script)]
    found = shutil.which("shadeedit")
    return [found] if found else [sys.executable, "-m", "mi_shadeedit.cli"]


def timed_demo(args: list[str], cache: Path, out: Path) -> float:
    """Seconds of one ``shadeedit demo`` in a fresh process using the kernel cache ``cache``.

    Raises
    ------
    RuntimeError
        If the command fails.
    """
    env = {**os.environ, "DRJIT_CACHE_DIR": str(cache)}
    cmd = [*demo_command(), "demo", "-o", str(out), *args]
    start = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return elapsed


@benchmark(NAME, order=40)
def run(cfg: Config) -> Iterator[Row]:
    """`shadeedit demo` wall time: first run in an empty DRJIT_CACHE_DIR, then the second."""
    args = cfg.pick([], ["--size", "16", "--spp", "1"])
    first, second, cached = [], [], []
    for _ in range(cfg.repeats):
        with tempfile.TemporaryDirectory(prefix="shadeedit-cold-") as tmp:
            cache = Path(tmp) / "kernels"
            cache.mkdir()
            out = Path(tmp) / "demo.png"
            first.append(timed_demo(args, cache, out))
            cached.append(len(list(cache.iterdir())))
            second.append(timed_demo(args, cache, out))
    label = "shadeedit demo " + (" ".join(args) if args else "(defaults: 4 panels 256^2, 16 spp)")
    t_first, t_second = median(first), median(second)
    yield Row(
        NAME,
        f"{label}, first run (empty kernel cache)",
        "s",
        t_first,
        first,
        target="state it",
        info={"kernels_cached_after_first_run": cached, "command": demo_command()},
    )
    yield Row(
        NAME,
        f"{label}, second run (warm kernel cache)",
        "s",
        t_second,
        second,
        baseline="first run",
        baseline_value=t_first,
        baseline_runs=first,
        ratio=t_second / t_first,
        ratio_label="x first run",
        target=f"<= {TARGET_SECOND_S:g} s",
        met=t_second <= TARGET_SECOND_S,
    )
