"""Farm: what rendering a shot through a local Dask cluster costs over rendering it in-process.

The same frames of a deforming mesh (an icosphere stretched and moved frame by frame, one
drag) are rendered by ``shadeedit render-sequence`` as a user runs it, each run a new process
writing into an empty folder, interleaved: (a) in that one process and (b) with
``--workers 1`` and ``--workers 2`` (a local Dask cluster). Both pay Python's start, the
imports and the scene's load alike. One worker measures the distribution itself (its process
uses every core, as the single one does); two share this machine's two cores. The cluster's
start-up (start and close of a ``LocalCluster``, no shot) is timed on its own; the per-frame
overhead is ``((cluster - start-up) - single) / N``. It holds every worker's own shot set-up
(loading the scene and the sequence; the client locates the edit's lookups once, while the
cluster starts, and hands them to the workers) and the scheduling of the tasks.

Each run is a process of its own because a process's frames depend on what else it holds:
Mitsuba compiles its virtual calls over the instances alive in the process, so a process
that loaded the scene several times (as this one does) runs other kernels than a worker or
the command, with another speed (15-35% here) and other last bits.

On a machine with as many cores as workers the cluster has no cores to gain: Dr.Jit's
threads already use them all in one process. What it buys is workers on other machines.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from mi_shadeedit import Session, register
from mi_shadeedit.geometry.generate import icosphere
from mi_shadeedit.geometry.meshio import write_ply

from .core import Config, Row, benchmark
from .scenes import write_scene
from .timing import median

NAME = "farm"
WORKERS = (1, 2)


def _shot_files(folder: Path, frames: int, size: int, subdivisions: int):
    """The deforming mesh's frames, the scene (frame 0's mesh) and one drag; the ShotSpec."""
    from mi_shadeedit.animation.spec import ShotSpec

    p, f, _ = icosphere(subdivisions)
    for i in range(frames):
        s = 1.0 + 0.04 * i
        write_ply(folder / f"frame_{i:04d}.ply", p * (s, 1.0, 1.0 / s) + (0.03 * i, 0, 0), f,
                  None)
    xml = write_scene(folder, "shot.xml", mesh=folder / "frame_0000.ply")
    params = (("width", size), ("height", size))
    session = Session(xml, **dict(params))
    session.drag_pixels((0.58 * size, 0.42 * size), (0.68 * size, 0.34 * size), radius=0.6)
    session.save_edits(folder / "edits.json")
    return ShotSpec(scene=str(xml), scene_params=params, edits=str(folder / "edits.json"),
                    meshes=((None, str(folder / "frame_####.ply")),))


def _command(spec, folder: Path, frames: int, size: int, spp: int, *more: str) -> float:
    """Seconds of one ``shadeedit render-sequence`` process rendering the shot."""
    args = [sys.executable, "-m", "mi_shadeedit.cli", "render-sequence", spec.scene,
            "--meshes", spec.meshes[0][1], "--edits", spec.edits, "--spp", str(spp),
            "--resolution", f"{size}x{size}", "--frames", f"0:{frames - 1}",
            "-o", str(folder / "f_####.png"), *more]
    t0 = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"render-sequence failed: {r.stderr.strip()[-500:]}")
    shutil.rmtree(folder)
    return seconds


@benchmark(NAME, order=60)
def run(cfg: Config) -> Iterator[Row]:
    """s for N frames in one process and on a 2-worker local cluster; start-up; per frame."""
    register()
    from mi_shadeedit.animation import farm

    frames = cfg.pick(32, 2)
    size = cfg.pick(256, 32)
    spp = cfg.pick(160, 1)
    repeats = 1 if cfg.smoke else min(cfg.repeats, 3)
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        tmp = Path(tmp)
        spec = _shot_files(tmp, frames, size, cfg.pick(2, 1))
        single = []
        cluster = {w: [] for w in WORKERS}
        starts = {w: [] for w in WORKERS}
        for i in range(repeats):
            single.append(_command(spec, tmp / f"single{i}", frames, size, spp))
            for w in WORKERS:
                cluster[w].append(_command(spec, tmp / f"cluster{w}-{i}", frames, size, spp,
                                           "--workers", str(w)))
                with farm._quiet():
                    t0 = time.perf_counter()
                    with farm._client(w, None):
                        pass
                    starts[w].append(time.perf_counter() - t0)
    t_ref = median(single)
    for w in WORKERS:
        t, startup = median(cluster[w]), median(starts[w])
        per_frame = ((t - startup) - t_ref) / frames
        info = {
            "workers": w,
            "mesh": f"icosphere({cfg.pick(2, 1)}), one drag (radius 0.6)",
            "startup_s": startup,
            "one_process_per_frame_s": t_ref / frames,
            "per_frame_overhead_s": per_frame,
        }
        yield Row(NAME, f"{frames} frames {size}x{size} {spp} spp, {w} worker(s)", "s", t,
                  cluster[w], baseline="one process", baseline_value=t_ref,
                  baseline_runs=single, ratio=t / t_ref, ratio_label="x one process",
                  target="<= 1.10 x one process" if w == 1 and not cfg.smoke else "",
                  met=(t / t_ref <= 1.10) if w == 1 and not cfg.smoke else None, info=info)
        yield Row(NAME, f"{w} worker(s): start-up, and overhead per frame", "s", per_frame,
                  [per_frame], ratio=per_frame * frames / t_ref,
                  ratio_label="x a frame in one process", info=info)
