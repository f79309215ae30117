"""Meshes: a drag step on a big mesh without UVs, its first load, and a frame of it.

- *mesh drag*: one move of a drag in progress (``DragInProgress.preview``): apply the stack
  (only the vertices the newest drag reaches are recomputed, older drags run on just those),
  project onto the mesh (fcpw), blend the normals, write the two vertex attributes and
  ``params.update()``. Baseline, same run: the whole stack evaluated from scratch at every
  vertex, which is what a move would cost without the incremental cache.
- *mesh load*: opening the scene (``Session``) and the first drag (building the mesh surface
  and its closest-point tree), in seconds; baseline ``mi.load_file`` of the same scene.
- *mesh frame*: ms per 256^2 frame of the edited mesh, against the same mesh with Mitsuba's
  ``diffuse``.
- *mesh at rest*: seconds from letting go of a drag (``commit``: the lattices made) to its
  exact frame at 384^2, 1 spp; baseline a frame of the same mesh with ``diffuse``.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import mitsuba as mi
import numpy as np

from mi_shadeedit import Session, register
from mi_shadeedit.edits.evaluate import lookup_sequential
from mi_shadeedit.geometry.generate import lumpy_sphere
from mi_shadeedit.geometry.meshio import write_ply

from .core import Config, Row, benchmark
from .scenes import write_scene
from .timing import KernelLog, interleaved, median, sync

TARGET_DRAG_MS = 50.0
TARGET_FRAME_RATIO = 1.10


def _mesh(folder: Path, subdivisions: int) -> tuple[Path, int]:
    """A lumpy icosphere PLY without UVs (7 subdivisions: 163,842 vertices), size about 1.

    ``subdivisions=0`` stands for the 1e6-vertex case: a 1412 x 706 latitude-longitude grid
    (998,991 vertices) with the same bumps.
    """
    if subdivisions == 0:
        from mi_shadeedit.geometry.generate import _lump
        from mi_shadeedit.geometry.mesh import area_weighted_normals
        from mi_shadeedit.geometry.uvsphere import uv_sphere

        d, _, _, f = uv_sphere((1412, 706))
        p = d * (1.0 + 0.15 * _lump(d, 0))[:, None]
        n = area_weighted_normals(p, f)
    else:
        p, f, n = lumpy_sphere(subdivisions)
    path = folder / f"lumpy{subdivisions}.ply"
    write_ply(path, p, f, normals=n)
    return path, len(p)


def _targets(session: Session, source, count: int, radius: float) -> list:
    """Points on the mesh around ``source`` at a third of the radius: a pointer circling."""
    surface = session.editable().surface
    s = np.asarray(source)
    t = np.cross(s, (0.3, 0.2, 1.0))
    t /= np.linalg.norm(t)
    u = np.cross(s / np.linalg.norm(s), t)
    angles = np.linspace(0, 2 * np.pi, count, endpoint=False)
    pts = s + (radius / 3) * (np.cos(angles)[:, None] * t + np.sin(angles)[:, None] * u)
    return list(surface.project_np(pts))


@benchmark("mesh drag", order=15)
def run_drag(cfg: Config) -> Iterator[Row]:
    """ms per move of a drag in progress on a 163,842-vertex mesh (and 1e6) without UVs."""
    register()
    cases = cfg.pick([(7, 0.3, 0), (7, 0.3, 16), (7, 0.6, 0), (0, 0.3, 0)], [(3, 0.3, 0)])
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        for subdivisions, radius, older in cases:
            mesh, vertices = _mesh(Path(tmp), subdivisions)
            scene = write_scene(tmp, f"lumpy{subdivisions}.xml", mesh=mesh)
            session = Session(scene, width=64, height=64)
            rng = np.random.default_rng(7)
            m = session.editable()
            for _ in range(older):  # an edited mesh: older drags all over it
                a = m.rest[rng.integers(len(m.rest))]
                session.drag(a, m.surface.project_np((a * 1.02 + 0.05)[None])[0],
                             radius=radius)
            source = m.rest[np.argmax(m.rest[:, 1] * -1)]  # the front of the mesh
            drag = session.begin_drag(source, radius=radius)
            targets = _targets(session, source, cfg.warmup + cfg.repeats + 1, radius)
            drag.preview(targets[-1])  # the first move builds the surface and the tree
            reached = float(np.mean(np.linalg.norm(m.rest - drag.drag.target, axis=1) < radius))
            stack = list(session.edits.drags)

            def move(i: int, drag=drag, targets=targets) -> None:
                drag.preview(targets[i + cfg.warmup])
                sync()

            def full(i: int, m=m, stack=stack) -> None:
                lookup_sequential(stack, m.field.rest, m.surface)

            with KernelLog() as timed:
                fast, slow = interleaved([move, full], cfg.repeats, warmup=cfg.warmup)
            drag.commit()
            t, t_ref = median(fast), median(slow)
            case = f"V={vertices} r={radius} +{older} older"
            target = f"<= {TARGET_DRAG_MS:g} ms" if vertices == 163_842 else ""
            yield Row(
                "mesh drag", case, "ms", t, fast,
                baseline="whole stack from scratch", baseline_value=t_ref, baseline_runs=slow,
                ratio=t_ref / t, ratio_label="x faster than the stack's lookups from scratch",
                target=target, met=(t <= TARGET_DRAG_MS) if target else None,
                info={"reached_fraction": reached, "kernels": timed.summary(),
                      "prepare_s": m.prepare_seconds, "backend": m.surface.backend},
            )


@benchmark("mesh load", order=16)
def run_load(cfg: Config) -> Iterator[Row]:
    """s to open a mesh scene and make its first drag (surface and tree built on first use)."""
    register()
    subdivisions = cfg.pick(7, 3)
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        mesh, vertices = _mesh(Path(tmp), subdivisions)
        scene = write_scene(tmp, "lumpy.xml", mesh=mesh)
        opened, first, plain = [], [], []
        for _ in range(max(cfg.repeats // 2, 1)):
            t0 = time.perf_counter()
            mi.load_file(str(scene))
            plain.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            session = Session(scene, width=64, height=64)
            opened.append(time.perf_counter() - t0)
            m = session.editable()
            a = m.rest[np.argmin(m.rest[:, 1])]
            t0 = time.perf_counter()
            session.drag(a, m.surface.project_np((a + (0.05, 0, 0.05))[None])[0])
            first.append(time.perf_counter() - t0)
        yield Row("mesh load", f"V={vertices} open", "s", median(opened), opened,
                  baseline="mi.load_file", baseline_value=median(plain), baseline_runs=plain,
                  ratio=median(opened) / median(plain), ratio_label="x mi.load_file")
        yield Row("mesh load", f"V={vertices} first drag", "s", median(first), first,
                  info={"prepare_s (surface, normals)": m.prepare_seconds})


def _with_twin(tmp: str, subdivisions: int, size: int):
    """A Session on the lumpy mesh and the same scene with Mitsuba's ``diffuse`` (kd) loaded
    plainly: ``(session, diffuse scene, vertex count)``."""
    mesh, vertices = _mesh(Path(tmp), subdivisions)
    scene = write_scene(tmp, "lumpy.xml", mesh=mesh)
    twin = write_scene(tmp, "lumpy-diffuse.xml", mesh=mesh,
                       bsdf={"type": "diffuse", "reflectance": "$kd"})
    session = Session(scene, width=size, height=size)
    return session, mi.load_file(str(twin), width=str(size), height=str(size)), vertices


@benchmark("mesh frame", order=21)
def run_frame(cfg: Config) -> Iterator[Row]:
    """ms per 256^2 frame of an edited 163,842-vertex mesh, against Mitsuba's diffuse."""
    register()
    subdivisions, size = cfg.pick((7, 256), (3, 32))
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        session, baseline, vertices = _with_twin(tmp, subdivisions, size)
        m = session.editable()
        a = m.rest[np.argmin(m.rest[:, 1])]
        session.drag(a, m.surface.project_np((a + (0.1, 0, 0.1))[None])[0], radius=0.4)
        for spp in cfg.pick([1, 16], [1]):
            def frame(scene, spp=spp):
                sync(mi.render(scene, spp=spp))

            frame(session.scene)
            frame(baseline)
            with KernelLog() as timed:
                edited, diffuse = interleaved(
                    [lambda i: frame(session.scene), lambda i: frame(baseline)], cfg.repeats,
                    warmup=0)
            t, t_ref = median(edited), median(diffuse)
            yield Row(
                "mesh frame", f"V={vertices} {size}x{size} {spp} spp", "ms", t, edited,
                baseline="diffuse", baseline_value=t_ref, baseline_runs=diffuse,
                ratio=t / t_ref, ratio_label="x diffuse",
                target=f"<= {TARGET_FRAME_RATIO:.2f}x diffuse",
                met=t / t_ref <= TARGET_FRAME_RATIO, info={"kernels": timed.summary()},
            )


TARGET_AT_REST_S = 0.3


@benchmark("mesh at rest", order=17)
def run_at_rest(cfg: Config) -> Iterator[Row]:
    """s from releasing a drag to its exact frame (lattices, 384^2, 1 spp), 163,842 vertices."""
    register()
    subdivisions, size = cfg.pick((7, 384), (3, 32))
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        session, baseline, vertices = _with_twin(tmp, subdivisions, size)
        m = session.editable()
        source = m.rest[np.argmax(m.rest[:, 1] * -1)]
        for radius in cfg.pick([0.3, 0.6], [0.3]):
            rest, plain = [], []
            runs = cfg.repeats + cfg.warmup
            # Every gesture ends somewhere else: no state of an earlier one is reused.
            targets = _targets(session, source, 3 * runs, radius)
            for k in range(runs):
                drag = session.begin_drag(source, radius=radius)
                for t in targets[k::runs][:3]:  # a short gesture, then let go
                    drag.preview(t)
                # No render here: a render settles the drag (makes it exact) first.
                t0 = time.perf_counter()
                drag.commit()
                session.render(spp=1)
                t1 = time.perf_counter()
                faces = len(m.lattice)
                sync(mi.render(baseline, spp=1))
                t2 = time.perf_counter()
                session.undo()
                if k >= cfg.warmup:
                    rest.append(t1 - t0)
                    plain.append(t2 - t1)
            t = median(rest)
            target = f"<= {TARGET_AT_REST_S:g} s" if vertices == 163_842 else ""
            yield Row(
                "mesh at rest", f"V={vertices} r={radius} {size}x{size}", "s", t, rest,
                baseline="a diffuse frame", baseline_value=median(plain), baseline_runs=plain,
                ratio=t / median(plain), ratio_label="x a diffuse frame", target=target,
                met=(t <= TARGET_AT_REST_S) if target else None,
                info={"faces with a lattice": faces},
            )
        yield from _at_rest_in_the_editor(cfg, Path(tmp) / "lumpy.xml", size, vertices,
                                          plain)


def _at_rest_in_the_editor(cfg: Config, scene: Path, size: int, vertices: int, plain: list
                           ) -> Iterator[Row]:
    """What a user waits for in the editor: the pointer goes up after a short drag ->
    the frame at rest, exact (the drag committed, its lattices made, 1 spp)."""
    from mi_shadeedit.ui.core import warm_up
    from mi_shadeedit.widget import Editor

    for radius in cfg.pick([0.3, 0.6], [0.3]):
        editor = Editor(scene, size=(size, size), radius=radius)
        warm_up(editor)
        editor.progressive.prepare()  # as while the pointer rests before a drag
        # The mesh's front is at the view's centre; the pointer circles a third of the
        # radius away (the view shows ~2.4 units over its height).
        c, step = size / 2, radius / 3 * size / 2.4
        runs = cfg.repeats + cfg.warmup
        times, faces = [], 0
        for k in range(runs):
            angles = 2 * np.pi * (k + np.arange(3) / 3) / runs
            pointer = [(c + step * np.cos(a), c + step * np.sin(a)) for a in angles]
            event = {"button": 1, "modifiers": ()}
            editor.handle_event({**event, "event_type": "pointer_down", "x": c, "y": c})
            for x, y in pointer:
                editor.handle_event({**event, "event_type": "pointer_move", "x": x, "y": y})
                editor.get_frame()
            x, y = pointer[-1]
            t0 = time.perf_counter()
            editor.handle_event({**event, "event_type": "pointer_up", "x": x, "y": y})
            # Its first frame may still show the corners' interpolation; the next one that
            # the editor draws makes the lattices (settles) and shows them.
            for _ in range(8):
                frame = editor.get_frame()
                if frame is not None and not editor.session.unsettled:
                    break
            t1 = time.perf_counter()
            if frame is None or editor.session.unsettled:
                raise RuntimeError("the editor's frame at rest was not the exact one")
            faces = len(editor.session.editable().lattice)
            editor.gestures.undo()
            editor.get_frame()
            if k >= cfg.warmup:
                times.append(t1 - t0)
        t = median(times)
        target = f"<= {TARGET_AT_REST_S:g} s" if vertices == 163_842 else ""
        yield Row(
            "mesh at rest", f"V={vertices} r={radius} {size}x{size}, in the editor", "s", t,
            times, baseline="a diffuse frame", baseline_value=median(plain),
            baseline_runs=plain, ratio=t / median(plain), ratio_label="x a diffuse frame",
            target=target, met=(t <= TARGET_AT_REST_S) if target else None,
            info={"measured": "pointer_up (the drag's last move and commit) -> the first"
                              " frame get_frame draws with the drag settled (its lattices"
                              " made), the frames before it included; first passes are"
                              " re-shaded from the drag's view",
                  "faces with a lattice": faces},
        )
