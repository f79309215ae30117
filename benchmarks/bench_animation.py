"""Animation: carrying an edit to a new frame, a frame's preparation, and compiles per frame.

- *carry*: ms to carry one stack's lookup to a new pose of a 163,842-vertex mesh
  (:func:`~mi_shadeedit.edits.carry.carry`: a gather at the moved vertices and the lattice
  samples). Baseline, same run: evaluating the stack's lookup anew at those vertices (what a
  frame would cost without surface coordinates).
- *frame pose*: ms of :meth:`Shot.show` for a new frame (the pose's vertices, Mitsuba's
  normals and acceleration structure, the carried attributes and tables), against Mitsuba's
  own cost of moving the mesh (setting ``vertex_positions`` and ``params.update()``).
- *sequence compiles*: kernels compiled while rendering frames after the first two (a moving
  mesh, a keyed edit, a turntable): must be 0.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import mitsuba as mi
import numpy as np

from mi_shadeedit import Session, register
from mi_shadeedit.animation import CameraPath, MeshSequence, Shot
from mi_shadeedit.edits.carry import carry
from mi_shadeedit.edits.evaluate import lookup_sequential
from mi_shadeedit.geometry.generate import lumpy_sphere
from mi_shadeedit.geometry.meshio import write_ply

from .core import Config, Row, benchmark
from .scenes import write_scene
from .timing import KernelLog, interleaved, median, sync

TARGET_CARRY_MS = 20.0


def _poses(p: np.ndarray, count: int) -> np.ndarray:
    """``count`` poses of a mesh: the top bends over and the whole breathes (non-rigid)."""
    out = []
    for k in range(count):
        a = 0.4 * np.sin(2 * np.pi * k / count)
        w = np.clip(p[:, 2], 0, None)[:, None]  # the upper half bends
        c, s = np.cos(a * w), np.sin(a * w)
        x = p[:, :1] * c - p[:, 2:] * s
        z = p[:, :1] * s + p[:, 2:] * c
        out.append(np.concatenate([x, p[:, 1:2], z], axis=1) * (1 + 0.05 * np.sin(k)))
    return np.stack(out)


def _setup(tmp: str, subdivisions: int, frames: int):
    p, f, n = lumpy_sphere(subdivisions)
    mesh = Path(tmp) / "lumpy.ply"
    write_ply(mesh, p, f, normals=None)
    scene = write_scene(tmp, "lumpy.xml", mesh=mesh)
    session = Session(scene, width=64, height=64)
    m = session.editable()
    a = m.rest[np.argmin(m.rest[:, 1])]
    session.drag(a, m.surface.project_np((a + (0.08, 0, 0.06))[None])[0], radius=0.3)
    poses = _poses(m.rest, frames)
    return session, MeshSequence.from_arrays(poses, f), poses


@benchmark("carry", order=60)
def run_carry(cfg: Config) -> Iterator[Row]:
    """ms to carry an edit to a new frame of a 163,842-vertex mesh (a gather)."""
    register()
    subdivisions = cfg.pick(7, 3)
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        session, seq, poses = _setup(tmp, subdivisions, 8)
        shot = Shot(session, seq)
        m = session.editable()
        shot.show(1)  # locates the lookup once
        located = shot._located_for(m.id, list(m.edits.drags))
        normals = [m.pose_normals(session.params, q) for q in poses]
        moved = m.field.rest.take(np.flatnonzero(located.moved))

        def gather(i: int) -> None:
            k = 1 + i % (len(poses) - 1)
            carry(located, m.faces, m.rest, poses[k], normals[k], m._normal_to_world)

        def anew(i: int) -> None:
            lookup_sequential(list(m.edits.drags), moved, m.surface)

        fast, slow = interleaved([gather, anew], cfg.repeats, warmup=cfg.warmup)
        t, t_ref = median(fast), median(slow)
        vertices = len(m.rest)
        target = f"<= {TARGET_CARRY_MS:g} ms" if vertices == 163_842 else ""
        yield Row("carry", f"V={vertices} moved={int(located.moved.sum())}", "ms", t, fast,
                  baseline="the lookup anew at the moved vertices", baseline_value=t_ref,
                  baseline_runs=slow, ratio=t_ref / t, ratio_label="x faster than a new lookup",
                  target=target, met=(t <= TARGET_CARRY_MS) if target else None,
                  info={"lattice_samples": int(located.lattice.samples)})

        # A whole frame's preparation against Mitsuba's own cost of moving the mesh.
        prefix = m.key_normal[: -len("vertex_shadeedit_normal")]
        key = f"{prefix}vertex_positions"

        def pose(i: int) -> None:
            shot.show(1 + i % (len(poses) - 1))
            sync()

        def plain(i: int) -> None:
            q = poses[1 + i % (len(poses) - 1)]
            session.params[key] = mi.Float(q.astype(np.float32).ravel())
            session.params.update()
            sync()

        runs = max(cfg.repeats // 2, 1)
        shown, moved_only = interleaved([pose, plain], runs, warmup=cfg.warmup)
        shot.close()
        yield Row("carry", f"V={vertices} frame pose", "ms", median(shown), shown,
                  baseline="Mitsuba moving the mesh", baseline_value=median(moved_only),
                  baseline_runs=moved_only,
                  ratio=median(shown) / median(moved_only),
                  ratio_label="x Mitsuba's cost of moving the mesh")


@benchmark("sequence compiles", order=61)
def run_compiles(cfg: Config) -> Iterator[Row]:
    """Kernels compiled per frame of a shot after its first two frames (target: 0)."""
    register()
    frames = cfg.pick(12, 5)
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        session, seq, _ = _setup(tmp, cfg.pick(5, 3), frames)
        session.key(0, radius=0.25)
        session.key(frames - 1, radius=0.4)
        shot = Shot(session, seq, camera=CameraPath.turntable(90))
        start = time.perf_counter()
        shot.render(0, spp=4)
        shot.render(1, spp=4)
        first = time.perf_counter() - start
        times = []
        with KernelLog() as log:
            for k in range(2, frames):
                t0 = time.perf_counter()
                shot.render(k, spp=4)
                times.append(time.perf_counter() - t0)
        shot.close()
        yield Row("sequence compiles", f"{frames - 2} frames after 2, keyed, turntable",
                  "kernels", float(log.compiled), [float(log.compiled)],
                  target="0", met=log.compiled == 0,
                  info={"launches": log.launches, "first_two_s": first,
                        "median_frame_s": median(times)})
