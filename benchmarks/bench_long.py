"""Long sessions: the cost of a drag when hundreds of edits lie below it.

Cycles of a drag (three moves, let go) and a 64^2 frame on a 10,242-vertex lumpy mesh without
UVs, one after another: each step is timed as it would be felt at that point of the session.
The figure is the median move of the last 50 cycles; the baseline, the median of the first 50
from the same run (the issue's target: the 500th within 1.5x the first).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mi_shadeedit import Session, register
from mi_shadeedit.geometry.generate import lumpy_sphere
from mi_shadeedit.geometry.meshio import write_ply

from .core import Config, Row, benchmark
from .scenes import write_scene
from .timing import median

NAME = "long session"
TARGET_GROWTH = 1.5


@benchmark(NAME, order=18)
def run(cfg: Config) -> Iterator[Row]:
    """ms per move of the n-th drag of a session, against the first ones (same run)."""
    register()
    cycles = cfg.pick(500, 12)
    window = cfg.pick(50, 4)
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        p, f, n = lumpy_sphere(cfg.pick(5, 3))
        write_ply(Path(tmp) / "lumpy.ply", p, f, normals=n)
        session = Session(write_scene(tmp, "lumpy.xml", mesh=Path(tmp) / "lumpy.ply"),
                          width=64, height=64)
        surface = session.editable().surface
        rng = np.random.default_rng(0)
        moves, commits, frames = [], [], []
        for _ in range(cycles):
            d = rng.normal(size=3)
            d[1] = -abs(d[1]) - 1  # the visible side
            a = surface.project_np([d / np.linalg.norm(d) * 1.1])[0]
            drag = session.begin_drag(a)
            steps = []
            for k in range(1, 4):
                b = surface.project_np([a + 0.04 * k * np.array([1.0, 0.0, 0.5])])[0]
                t0 = time.perf_counter()
                drag.preview(b)
                steps.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            drag.commit()
            t1 = time.perf_counter()
            session.render(spp=1)
            t2 = time.perf_counter()
            moves.append(1e3 * median(steps))
            commits.append(1e3 * (t1 - t0))
            frames.append(1e3 * (t2 - t1))
        first, last = moves[:window], moves[-window:]
        t, t0 = median(last), median(first)
        yield Row(
            NAME, f"V={len(p)}, move of drag {cycles} (last {window})", "ms", t, last,
            baseline=f"the first {window} drags", baseline_value=t0, baseline_runs=first,
            ratio=t / t0, ratio_label="x the first drags",
            target=f"<= {TARGET_GROWTH:g}x the first", met=t / t0 <= TARGET_GROWTH,
            info={"commit_ms_first": median(commits[:window]),
                  "commit_ms_last": median(commits[-window:]),
                  "frame_ms_first": median(frames[:window]),
                  "frame_ms_last": median(frames[-window:])},
        )
