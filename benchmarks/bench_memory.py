"""Memory: peak RSS of a process that edits a big mesh with many drags, vs an unedited render."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from mi_shadeedit.geometry.uvsphere import write_uv_sphere

from .core import Config, Row, benchmark
from .scenes import ROOT, write_scene
from .timing import median

NAME = "memory"


def segments_for(vertices: int) -> tuple[int, int]:
    """UV-sphere segments (U, V = U / 2) with at least ``vertices`` = (U + 1)(V + 1) vertices."""
    v = max(2, math.ceil((math.sqrt(1 + 8 * vertices) - 3) / 4))
    return 2 * v, v


def measure(scene: Path, drags: int, size: int) -> dict:
    """Run the child process once and return its report."""
    cmd = [sys.executable, "-m", "benchmarks._memory_child", str(scene), str(drags), str(size)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


@benchmark(NAME, order=50)
def run(cfg: Config) -> Iterator[Row]:
    """peak RSS editing a 1e6-vertex mesh with 64 drags, vs Mitsuba alone with diffuse.

    Each measurement is a process of its own. The baseline renders the same mesh with
    Mitsuba's ``diffuse`` and no shadeedit (the floor); the unedited Session is in the info.

    Two meshes: a UV sphere (edited as the sphere it samples: no charts) and the lumpy
    latitude-longitude grid of the mesh benchmarks (a mesh like any other: its topology and
    the edits' charts).
    """
    from .bench_mesh import _mesh

    vertices = cfg.pick(1_000_000, 10_000)
    drags = cfg.pick(64, 8)
    size = cfg.pick(256, 32)
    repeats = 1  # peak RSS barely varies (a few MiB); each run loads the mesh anew, minutes
    with tempfile.TemporaryDirectory(prefix="shadeedit-mem-") as tmp:
        sphere = Path(tmp) / "sphere.ply"
        write_uv_sphere(sphere, segments_for(vertices))
        lumpy, _ = _mesh(Path(tmp), cfg.pick(0, 3))
        # The lumpy mesh takes 16 of the drags: each of these (r = 0.45 on a mesh of size
        # about 1) builds a chart over a quarter of the mesh and refines ~100k faces, seconds
        # a drag at 1e6 vertices.
        cases = (("UV sphere", sphere, drags), ("lumpy mesh", lumpy, max(drags // 4, 1)))
        for label, mesh, count in cases:
            scene = write_scene(tmp, f"big-{mesh.stem}.xml", mesh=mesh)
            twin = write_scene(tmp, f"big-{mesh.stem}-diffuse.xml", mesh=mesh,
                               bsdf={"type": "diffuse", "reflectance": "$kd"})
            edited, plain, mitsuba = [], [], []
            for _ in range(repeats):
                mitsuba.append(measure(twin, -1, size))
                plain.append(measure(scene, 0, size))
                edited.append(measure(scene, count, size))
            yield _row(label, edited, plain, mitsuba, count, size, mesh)


def _row(label: str, edited: list, plain: list, mitsuba: list, drags: int, size: int,
         mesh: Path) -> Row:
    rss = [r["peak_mib"] for r in edited]
    rss0 = [r["peak_mib"] for r in plain]
    rss_mitsuba = [r["peak_mib"] for r in mitsuba]
    n = edited[0]["vertices"]
    t, t0, t_mitsuba = median(rss), median(rss0), median(rss_mitsuba)
    return Row(
        NAME,
        f"{label}, {n:,} vertices, {drags} drags, render {size}x{size} 1 spp",
        "MiB",
        t,
        rss,
        # Mitsuba alone with its ``diffuse`` on the same mesh: the floor no plugin goes under.
        baseline="Mitsuba diffuse",
        baseline_value=t_mitsuba,
        baseline_runs=rss_mitsuba,
        ratio=t / t_mitsuba,
        ratio_label="x Mitsuba diffuse",
        target="state it",
        info={
            "unedited_mib": t0,
            "unedited_runs": rss0,
            "x_unedited": t / t0,
            "extra_mib": t - t0,
            "peak_mib_after_stage_mitsuba_diffuse": mitsuba[0]["peak_mib_after"],
            "peak_mib_after_stage": edited[0]["peak_mib_after"],
            "peak_mib_after_stage_unedited": plain[0]["peak_mib_after"],
            "rss_mib_after_stage": edited[0]["rss_mib_after"],
            "rss_mib_after_stage_unedited": plain[0]["rss_mib_after"],
            "edit_s": median([r["edit_s"] for r in edited]),
            "load_s": median([r["load_s"] for r in edited]),
            "mesh_file_mib": mesh.stat().st_size / 2**20,
            "ru_maxrss_mib": [r["ru_maxrss_mib"] for r in edited],
            "how": "one process per run (python -m benchmarks._memory_child), VmHWM",
        },
    )
