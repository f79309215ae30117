"""Edit application: lookups L(X) for V vertices x K drags through ``Edits.lookup_dr``."""

from __future__ import annotations

from collections.abc import Iterator

import mitsuba as mi
import numpy as np

from mi_shadeedit import Edits, Sphere, register

from .core import Config, Row, benchmark
from .reference import lookup_numpy
from .timing import KernelLog, interleaved, median, sync
from .workload import random_drags, sphere_points

NAME = "edit application"
#: The headline case and its targets.
HEADLINE = (1_000_000, 64)
TARGET_MS = 25.0
TARGET_SPEEDUP = 10.0


def _case(v: int, k: int) -> str:
    return f"V=1e{round(np.log10(v))} K={k}" if v == 10 ** round(np.log10(v)) else f"V={v} K={k}"


@benchmark(NAME, order=10)
def run(cfg: Config) -> Iterator[Row]:
    """ms to compute lookups for V vertices x K drags, Dr.Jit vs a numpy reference."""
    import drjit as dr

    register()  # the variant the runner chose (or the default)
    sizes = cfg.pick([10_000, 100_000, 1_000_000], [1_000])
    counts = cfg.pick([1, 8, 64], [1, 8])
    surface = Sphere()
    for v in sizes:
        pts = sphere_points(v)
        x = mi.Point3f(*pts)
        sync(x)
        for k in counts:
            # A new drag set (same count, new values) for every run: a drag being moved.
            n = cfg.warmup + cfg.repeats
            sets = [random_drags(k, seed=1000 * k + i) for i in range(n)]
            edits = [Edits(s) for s in sets]
            out: dict[str, np.ndarray] = {}

            def drjit_run(i: int, edits=edits, x=x, out=out) -> None:
                y = edits[i].lookup_dr(x, surface)
                sync(y)
                out["drjit"] = y

            def numpy_run(i: int, sets=sets, pts=pts, out=out) -> None:
                out["numpy"] = lookup_numpy(pts, sets[i])

            with KernelLog() as warm:
                drjit_run(-cfg.warmup)
            numpy_run(-cfg.warmup)
            with KernelLog() as timed:
                fast, slow = interleaved(
                    [lambda i: drjit_run(i + cfg.warmup), lambda i: numpy_run(i + cfg.warmup)],
                    cfg.repeats,
                    warmup=0,
                )
            err = float(np.abs(np.array(out["drjit"]) - out["numpy"]).max())
            t, t_ref = median(fast), median(slow)
            speedup = t_ref / t
            targets = ["0 kernels compiled while values change"]
            met = timed.compiled == 0 and timed.launches >= cfg.repeats
            if (v, k) == HEADLINE:
                targets[:0] = [f"<= {TARGET_MS:g} ms", f">= {TARGET_SPEEDUP:g}x numpy"]
                met = met and t <= TARGET_MS and speedup >= TARGET_SPEEDUP
            yield Row(
                NAME,
                _case(v, k),
                "ms",
                t,
                fast,
                baseline="numpy per-component",
                baseline_value=t_ref,
                baseline_runs=slow,
                ratio=speedup,
                ratio_label="speed-up vs numpy",
                target=", ".join(targets),
                met=met,
                info={
                    "vertices": v,
                    "drags": k,
                    "warmup_kernels": warm.summary(),
                    "timed_kernels": timed.summary(),
                    "max_abs_diff_vs_numpy": err,
                    "ns_per_vertex_drag": t * 1e6 / (v * k),
                    "drjit_threads": dr.thread_count(),
                },
            )
