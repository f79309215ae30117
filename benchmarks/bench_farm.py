"""Farm: what rendering a shot through a local Dask cluster costs over rendering it in-process.

The same frames of a deforming mesh (an icosphere stretched and moved frame by frame, one
drag) are rendered (a) in this process by ``render_sequence`` and (b) by ``render_on_cluster``
with 1 and with 2 worker processes, each run into an empty folder, interleaved. One worker
measures the distribution itself (its process uses every core, as the single one does); two
share this machine's two cores. The cluster's start-up
(start and close of a 2-worker ``LocalCluster``, no shot) is timed on its own; the per-frame
overhead is ``((cluster - start-up) - single) / N``. It holds every worker's own shot set-up
(loading the scene and the sequence; the client locates the edit's lookups once, while the
cluster starts, and hands them to the workers) and the scheduling of the tasks.

On a machine with as many cores as workers the cluster has no cores to gain: Dr.Jit's
threads already use them all in one process. What it buys is workers on other machines.
"""

from __future__ import annotations

import shutil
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


def _seconds(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


@benchmark(NAME, order=60)
def run(cfg: Config) -> Iterator[Row]:
    """s for N frames in one process and on a 2-worker local cluster; start-up; per frame."""
    register()
    from mi_shadeedit.animation import farm
    from mi_shadeedit.animation.output import render_sequence

    frames = cfg.pick(32, 2)
    size = cfg.pick(256, 32)
    spp = cfg.pick(160, 1)
    repeats = 1 if cfg.smoke else min(cfg.repeats, 2)
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        tmp = Path(tmp)
        spec = _shot_files(tmp, frames, size, cfg.pick(2, 1))
        t0 = time.perf_counter()  # what each process pays once: build, the first frame's show
        shot = spec.build()
        shot.show(0)
        setup = time.perf_counter() - t0
        frame_s = median([_seconds(lambda f=f: shot.render(f, spp)) for f in range(1, frames)])
        shot.close()
        single = []
        cluster = {w: [] for w in WORKERS}
        starts = {w: [] for w in WORKERS}
        for i in range(repeats):
            out = tmp / f"single{i}"
            single.append(_seconds(lambda out=out: render_sequence(
                spec, str(out / "f_####.png"), spp=spp, progress=False)))
            shutil.rmtree(out)
            for w in WORKERS:
                out = tmp / f"cluster{w}-{i}"
                cluster[w].append(_seconds(lambda out=out, w=w: farm.render_on_cluster(
                    spec, str(out / "f_####.png"), spp=spp, progress=False, workers=w)))
                shutil.rmtree(out)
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
            "shot_setup_s": setup,
            "frame_in_process_s": frame_s,
            "per_frame_overhead_s": per_frame,
        }
        yield Row(NAME, f"{frames} frames {size}x{size} {spp} spp, {w} worker(s)", "s", t,
                  cluster[w], baseline="one process", baseline_value=t_ref,
                  baseline_runs=single, ratio=t / t_ref, ratio_label="x one process",
                  target="<= 1.10 x one process" if w == 1 and not cfg.smoke else "",
                  met=(t / t_ref <= 1.10) if w == 1 and not cfg.smoke else None, info=info)
        yield Row(NAME, f"{w} worker(s): start-up, and overhead per frame", "s", per_frame,
                  [per_frame], ratio=per_frame / frame_s if frame_s else float("nan"),
                  ratio_label="x a frame's render", info=info)
