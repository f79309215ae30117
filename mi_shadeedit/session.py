"""A scene and the edit stacks of its editable shapes: what the CLI and the editor drive.

The Session is a thin coordinator. Loading is :mod:`.loading`, per-shape edit data
:mod:`.editable`, picking :mod:`.picking`, cameras :mod:`.cameras` and rendering in passes
:mod:`.rendering`.
"""

from __future__ import annotations

import difflib
import gc
import os
import re
from dataclasses import dataclass
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from . import register
from .bsdf import bsdf_class
from .buffers import dr_float
from .cameras import Cameras
from .editable import EditableMesh, EditableShape, EditableSphere
from .edits import Drag, EditFile, Edits
from .edits.evaluate import MODES
from .edits.keys import Keys
from .errors import ShadeEditError, check_interrupted, checked_calls
from .heap import release_free_memory
from .keyframes import KeyTable
from .lights import check_lights
from .loading import load_dict, load_scene
from .picking import cast, nearest_on_screen
from .threads import limit_blas
from .values import choice, mitsuba_message, number, point3, show, string

#: The keyword arguments a drag takes besides its points (see :meth:`Session.drag`).
KERNEL_ARGS = ("kernel", "radius", "distance")


@dataclass(frozen=True)
class Pick:
    """A surface point under a pixel: the shape's id and the object-space point."""

    shape: str
    point: tuple[float, float, float]


class DragInProgress:
    """A drag being made: it follows :meth:`preview` targets, then is committed or cancelled.

    Made by :meth:`Session.begin_drag`. While it moves, only the points the newest drag
    reaches are recomputed.
    """

    def __init__(self, session: Session, shape: str, source, kernel_args: dict):
        self.session, self.shape = session, shape
        self.source = tuple(float(v) for v in source)
        self.kernel_args = kernel_args
        self.drag: Drag | None = None  # the provisional top of the shape's stack

    @property
    def _edits(self) -> Edits:
        return self.session.shapes[self.shape].edits

    def preview(self, target) -> Drag | None:
        """Move the drag's target; the scene shows the result (None: back at the source)."""
        target = point3(target, "target")
        if np.linalg.norm(np.subtract(target, self.source)) == 0:
            return self.show(None)
        editable = self.session.shapes[self.shape]
        return self.show(editable.make_drag(self.source, target, **self.kernel_args),
                         snapped=True)

    def show(self, edit, snapped: bool = False) -> Drag | None:
        """Make ``edit`` (any kind; None: no edit) the one in progress; the scene shows it.

        The editor's operator gestures use this: the pointer sets a scale factor or an
        angle, not a target. ``snapped``: its points are on the surface already.
        """
        if edit is None:
            self._withdraw()
        else:
            if not snapped:
                edit = self.session.shapes[self.shape].snap(edit)
            if self.drag is None:
                self._edits.drags.append(edit)  # provisional: redo stays until commit
            else:
                self._edits.replace_newest(edit)
            self.drag = edit
        self.session.apply(self.shape, fast=True)
        return self.drag

    def _withdraw(self) -> None:
        if self.drag is not None:
            self._edits.discard()
            self.drag = None

    def commit(self) -> Drag | None:
        """Keep the drag (None if it ended where it began)."""
        if self.drag is not None:
            self._edits.discard()
            self.session._push(self.shape, self.drag)
        self.session._in_progress = None
        return self.drag

    def cancel(self) -> None:
        """Take the drag back, as if it never happened."""
        self._withdraw()
        self.session._in_progress = None
        self.session.apply(self.shape)


@checked_calls
class Session:
    """An editable scene: edit stacks, rendering and pixel picking.

    Parameters
    ----------
    scene_path
        A Mitsuba XML scene, or the name of a bundled one (``"sphere"``). Shapes with a
        ``shadeedit`` material are editable: any mesh, and Mitsuba's ``sphere``.
    variant
        Mitsuba variant (default: the active one, else ``llvm_ad_rgb``).
    shape
        Id of the shape that drags without a shape (and version 1 edit files) edit; default:
        the first editable one.
    mode
        Edit composition, ``"sequential"`` (default) or ``"paper"``.
    **scene_params
        Values for the scene's ``<default>`` parameters, like Mitsuba's ``-D key=value``
        (strings, numbers or sequences of numbers). ``width`` and ``height`` set the image size
        of any scene, also of one that declares no ``<default>`` for them.

    Raises
    ------
    ShadeEditError
        For every bad argument (naming it), and a scene that cannot be loaded.

    Examples
    --------
    >>> s = Session("sphere", width=256, height=256)
    >>> s.drag_pixels((100, 90), (140, 120))
    >>> image = s.render(spp=8)          # (256, 256, 3) float32
    """

    def __init__(
        self,
        scene_path: str | os.PathLike,
        variant: str | None = None,
        shape: str | None = None,
        mode: str = "sequential",
        **scene_params,
    ):
        if variant is not None:
            string(variant, "variant", "a Mitsuba variant's name such as 'llvm_ad_rgb'")
        choice(mode, "mode (the edit mode)", MODES)
        if shape is not None:
            string(shape, "shape", "a shape id (a string)")
        register(variant)
        limit_blas()
        # Scenes no longer referenced but not yet collected keep their shapes in Dr.Jit's
        # registry: a kernel then called one of a shape's methods once over one instance and
        # once over several, and Dr.Jit 1.5 emitted that function twice under one name
        # (GlobalKey(hash, Callable) and (hash, IndirectCallable) in drjit-core's eval.cpp):
        # LLVM refused the module, "invalid redefinition of function", and the process
        # aborted (the test suite, in some orders). Collected here, they are gone.
        gc.collect()
        path = _scene_file(scene_path)
        self.scene_path = path
        try:
            loaded = load_scene(path, **scene_params)
        except ShadeEditError:
            raise
        except Exception as e:  # Mitsuba reports every load problem as RuntimeError
            check_interrupted()  # a Ctrl-C inside a plugin Mitsuba ran: not a load error
            raise ShadeEditError(f"cannot load scene {_shown(path)}:"
                                 f" {_load_message(e, path, scene_params)}") from None
        check_interrupted()
        check_lights(loaded.scene)
        self.scene = loaded.scene
        self.shapes: dict[str, EditableShape] = {}
        self.unsupported: dict[str, str] = {}  # shadeedit shapes that cannot take edits
        plugin = bsdf_class()
        meshes = []
        for s in self.scene.shapes():
            info = loaded.shapes.get(s.id())
            if info is None or not isinstance(s.bsdf(), plugin):
                continue
            if s.is_mesh() and "vertex_positions" in mi.traverse(s):
                EditableMesh.add_attributes(s)
                meshes.append((info, s))
            elif info.plugin == "sphere":
                self.shapes[info.id] = EditableSphere(info, s, mode, s.bsdf())
            else:
                self.unsupported[info.id] = info.plugin
        self.params = mi.traverse(self.scene)
        for info, s in meshes:
            self.shapes[info.id] = EditableMesh(info, s, mode, self.params)
        self.shapes = dict(sorted(self.shapes.items(), key=lambda kv: _order(self.scene, kv[1])))
        self.mode = mode
        if shape is not None:
            self._check_shape(shape)
        self.default_shape = shape or next(iter(self.shapes), None)
        self._shape_named = shape is not None
        self._history: list[str] = []  # shape of each edit, oldest first (for undo)
        self._redo_history: list[str] = []
        self._keys = KeyTable(self.shapes)
        #: The frame whose keyed edits are on show (None: the edits' own values).
        self.frame: float | None = None
        self._in_progress: DragInProgress | None = None
        self._fast: set[str] = set()  # shapes whose fast apply is on show (see settle)
        self._originals_released = False  # see apply
        self.last_changed = False
        if not self.scene.sensors():
            raise ShadeEditError(f"scene {path.name} has no sensor (camera) to render from")
        self.cameras = Cameras(self.scene.sensors()[0])
        #: Mitsuba's default when a scene names no integrator: path tracing.
        self.integrator = self.scene.integrator() or load_dict({"type": "path"})

    # ------------------------------------------------------------ shapes
    def _check_shape(self, shape_id: str) -> EditableShape:
        string(shape_id, "shape", "a shape id (a string)")
        if shape_id in self.shapes:
            return self.shapes[shape_id]
        if shape_id in self.unsupported:
            raise ShadeEditError(
                f"shape {shape_id!r} is a {self.unsupported[shape_id]!r}: only meshes and"
                " spheres take edits (it renders unedited)")
        editable = ", ".join(self.shapes) or "none"
        raise ShadeEditError(
            f"scene {self.scene_path.name} has no editable shape {shape_id!r}"
            f" (editable: {editable})")

    def editable(self, shape: str | None = None) -> EditableShape:
        """The editable shape ``shape`` (default: the session's default shape)."""
        shape = self.default_shape if shape is None else shape
        if shape is None:
            if self.unsupported:
                return self._check_shape(next(iter(self.unsupported)))
            raise ShadeEditError(
                f"scene {self.scene_path.name} has no shape with a shadeedit material"
                " (use <bsdf type=\"shadeedit\"> on the object to edit)")
        return self._check_shape(shape)

    @property
    def edits(self) -> Edits:
        """The edit stack of the default shape."""
        return self.editable().edits

    @property
    def edit_count(self) -> int:
        """Edits over all shapes."""
        return sum(len(s.edits) for s in self.shapes.values())

    @property
    def surface(self):
        """The default shape's object-space surface."""
        return self.editable().surface

    # ------------------------------------------------------------- edits
    def apply(self, shape: str | None = None, fast: bool = False) -> None:
        """Write the current edits of ``shape`` (default: every shape) into the scene.

        ``fast`` (a drag in progress): the faces the newest edit reaches may show their
        corners' lookup interpolated until an exact apply (every render makes one).
        """
        targets = list(self.shapes.values()) if shape is None else [self._check_shape(shape)]
        changed = False
        for editable in targets:
            if isinstance(editable, EditableMesh):
                changed |= editable.apply(self.params, exact=not fast)
            else:
                editable.apply(self.params)
                changed = True
        #: Whether the last apply changed what the scene shows (a commit after fast moves
        #: that brought the exact lattices: a progressive frame must start again).
        self.last_changed = changed
        self._write_lattices()
        self.params.update()
        if changed and not self._originals_released:
            # The meshes' attributes as loaded were Dr.Jit's own allocations; replaced by
            # numpy-backed ones, they wait in Dr.Jit's cache for a buffer of their size that
            # never comes (32 MB at 1e6 vertices): handed back once.
            dr.flush_malloc_cache()
            self._originals_released = True
        if changed and not fast:
            release_free_memory()
        ids = {editable.id for editable in targets}
        self._fast = self._fast | ids if fast else self._fast - ids

    @property
    def unsettled(self) -> bool:
        """Whether a fast apply is on show (see :meth:`settle`)."""
        return bool(self._fast)

    def settle(self) -> bool:
        """Make what the scene shows exact after fast applies (a drag that moved: the
        lattices of the faces it reaches); returns whether that changed anything. Every
        render does this first; the editor does it when the pointer rests."""
        if not self._fast:
            return False
        self.apply()
        return self.last_changed

    def _write_lattices(self) -> None:
        """The materials' lattice tables (where a mesh's lattice changed) and face flags."""
        meshes = [m for m in self.shapes.values() if isinstance(m, EditableMesh)]
        materials: dict[int, list[EditableMesh]] = {}
        for m in meshes:
            materials.setdefault(id(m.shape.bsdf()), []).append(m)
        for group in materials.values():
            if any(m.lattice_changed for m in group):
                records, samples, base = [], [], 0
                for m in group:
                    m.record_base = base
                    rec, smp = m.lattice_tables(sum(len(x) for x in samples))
                    records.append(rec)
                    samples.append(smp)
                    base += len(rec)
                    m.lattice_changed = False
                # (One mesh's tables as they are: a copy is 53 MB at a million samples.)
                group[0].shape.bsdf().set_lattices(
                    records[0] if len(records) == 1 else np.concatenate(records),
                    samples[0] if len(samples) == 1 else np.concatenate(samples))
            for m in group:
                self.params[m.key_edited] = dr_float(m.face_flags())

    def _push(self, shape: str, drag: Drag) -> None:
        for s in self.shapes.values():
            s.edits._redo.clear()
        self._keys.edit_pushed(shape, len(self.shapes[shape].edits))
        self.shapes[shape].edits.push(drag)
        self._history.append(shape)
        self._redo_history.clear()
        self._show(shape)

    # ------------------------------------------------------------- keys
    def keys(self, shape: str | None = None) -> dict[int, Keys]:
        """The keys of ``shape``'s edits, by the edit's position in its stack (from 0)."""
        return dict(self._keys.of(self.editable(shape).id))

    def key(self, frame: int, edit: int = -1, shape: str | None = None, **values) -> Keys:
        """Key parameters of one edit at ``frame`` (undoable like an edit).

        ``edit``: its position in ``shape``'s stack (default: the newest); ``values``:
        parameter=value, e.g. ``target=(x, y, z)``, ``radius=0.4``, ``factor=1.5`` (see
        :func:`~mi_shadeedit.edits.keys.animatable`). Points are snapped onto the surface.
        Keys already at ``frame`` are replaced. Returns the edit's keys.

        Raises
        ------
        ShadeEditError
            Naming the argument: no such edit, a parameter the edit's kind has not, a value
            of the wrong kind or one the edit refuses, a frame that is not a whole number.
        """
        from .edits import snap_edits
        from .edits.keys import _frame, animatable

        frame = _frame(frame, "frame")
        editable = self.editable(shape)
        stack = editable.edits.drags
        index = number(edit, "edit", lo=-len(stack), hi=len(stack) - 1, integer=True) \
            if stack else None
        if index is None:
            raise ShadeEditError(f"shape {editable.id!r} has no edit to key")
        index %= len(stack)
        if not values:
            raise ShadeEditError("key needs at least one parameter=value to key")
        base = stack[index]
        kinds = animatable(base)
        checked = Keys.checked({k: [[frame, v]] for k, v in values.items()}, base)
        keyed = dict(checked.values_at(frame))
        points = {k: v for k, v in keyed.items() if kinds[k] == "point"}
        if points:  # snapped as the edit's own points are
            import dataclasses

            snapped = snap_edits([dataclasses.replace(base, **points)], editable.surface,
                                 numbered=False)[0]
            keyed.update({k: getattr(snapped, k) for k in points})
        keys = self._keys.of(editable.id).get(index, Keys()).with_key(frame, keyed, base)
        self._keys.set(editable.id, index, keys, len(self._history))
        self._show(editable.id)
        return keys

    def edits_at(self, frame: float, shape: str | None = None) -> list:
        """``shape``'s edits at ``frame``: keyed parameters interpolated, points snapped."""
        frame = number(frame, "frame")
        editable = self.editable(shape)
        keys = self._keys.of(editable.id)
        return [keys[i].at(g, frame, editable.surface) if i in keys else g
                for i, g in enumerate(editable.edits.drags)]

    def show_frame(self, frame: float | None) -> None:
        """Show the edits at ``frame`` (their keys interpolated); None: their own values."""
        self.frame = None if frame is None else number(frame, "frame")
        self._show(None)

    def _show(self, shape: str | None) -> None:
        """Set what each shape shows for the current frame, and apply."""
        for editable in (self.shapes.values() if shape is None else [self.shapes[shape]]):
            keyed = self.frame is not None and self._keys.of(editable.id)
            editable.shown = self.edits_at(self.frame, editable.id) if keyed else None
        self.apply(shape)

    def drag(self, source, target, shape: str | None = None, **kernel_args) -> Drag:
        """Add a drag from ``source`` to ``target`` (object-space points on ``shape``).

        ``kernel_args``: ``kernel`` ("wendland" or "inverse"; default: the edit mode's, see
        :attr:`Edits.default_kernel`), ``radius`` (default ``3 |A - B|``) and ``distance``
        ("euclidean", the paper's and the default, or "geodesic").
        """
        _check_kernel_args(kernel_args, "drag")
        editable = self.editable(shape)
        kernel_args.setdefault("kernel", editable.edits.default_kernel)
        drag = editable.make_drag(source, target, **kernel_args)
        self._push(editable.id, drag)
        return drag

    def edit(self, edit, shape: str | None = None):
        """Add an edit of any kind on ``shape``: snapped onto it, pushed, undoable, saved.

        ``edit`` is a record (:class:`~.edits.Drag`, :class:`~.edits.Scale`,
        :class:`~.edits.Rotate`, :class:`~.edits.Split`, :class:`~.edits.Square`) or its
        edit-file dictionary, e.g. ``{"type": "scale", "center": [x, y, z], "factor": 1.5,
        "radius": 0.8}`` (a ``"shape"`` in it names the shape when ``shape`` is None). Returns
        the record as pushed (its points snapped onto the surface).
        """
        from .edits import Edit, edit_from_dict

        if isinstance(edit, dict):
            if shape is None:
                shape = edit.get("shape")
            edit = edit_from_dict(edit)
        if not isinstance(edit, Edit):
            raise ShadeEditError(
                f"an edit must be an edit record or its dictionary, got {type(edit).__name__}")
        editable = self.editable(shape)
        edit = editable.snap(edit)
        self._push(editable.id, edit)
        return edit

    def begin_drag(self, source, shape: str | None = None, **kernel_args) -> DragInProgress:
        """Start a drag at the object-space point ``source``; see :class:`DragInProgress`."""
        _check_kernel_args(kernel_args, "begin_drag")
        source = point3(source, "source")
        editable = self.editable(shape)
        kernel_args.setdefault("kernel", editable.edits.default_kernel)
        Drag(source, source, **kernel_args)  # its kernel, radius and distance checked now
        if self._in_progress is not None:
            self._in_progress.cancel()
        self._in_progress = DragInProgress(self, editable.id, source, kernel_args)
        return self._in_progress

    def drag_pixels(self, start, end, resolution=None, sensor=None, **kernel_args) -> Drag:
        """Drag from pixel ``start`` to pixel ``end`` ((x, y), x right, y down).

        The start must lie on an editable object; an end off that object drags to the point
        of it nearest the end on screen (past the silhouette: the silhouette). Pixels are the
        scene camera's at ``resolution``, or ``sensor``'s.
        """
        _check_kernel_args(kernel_args, "drag_pixels")
        start, end = _pixel(start, "start"), _pixel(end, "end")
        a = self.pick(*start, resolution=resolution, sensor=sensor)
        if a is None:
            camera = self.camera(resolution) if sensor is None else _sensor(sensor)
            w, h = (int(v) for v in camera.film().crop_size())
            if not (0 <= start[0] <= w and 0 <= start[1] <= h):
                raise ShadeEditError(f"pixel {tuple(start)} is outside the {w}x{h} image")
            raise ShadeEditError(f"pixel {tuple(start)} is not on an editable object")
        b = self.pick(*end, resolution=resolution, nearest=True, sensor=sensor, shape=a.shape)
        if b is None:
            raise ShadeEditError(f"shape {a.shape!r} shows nowhere in the image")
        return self.drag(a.point, b.point, shape=a.shape, **kernel_args)

    def undo(self) -> Drag | None:
        """Take back the newest edit, whichever shape it was on, or the newest key action
        (returns the edit it changed; None if there is nothing to undo)."""
        if self._keys.newest_to_undo(len(self._history)):
            shape, index = self._keys.undo()
            self._show(shape)
            return self.shapes[shape].edits.drags[index]
        if not self._history:
            return None
        shape = self._history.pop()
        g = self.shapes[shape].edits.undo()
        self._redo_history.append(shape)
        self._show(shape)
        return g

    def redo(self) -> Drag | None:
        """Re-apply the last undone edit or key action (None if there is none)."""
        if self._keys.newest_to_redo(len(self._history)):
            shape, index = self._keys.redo()
            self._show(shape)
            return self.shapes[shape].edits.drags[index]
        if not self._redo_history:
            return None
        shape = self._redo_history.pop()
        g = self.shapes[shape].edits.redo()
        self._history.append(shape)
        self._show(shape)
        return g

    def edit_file(self) -> EditFile:
        """All edits, in the order they were made, with their shapes."""
        taken = {s: 0 for s in self.shapes}
        entries, keys = [], {}
        for shape in self._history:
            entries.append((shape, self.shapes[shape].edits.drags[taken[shape]]))
            if self._keys.of(shape).get(taken[shape]):
                keys[len(entries) - 1] = self._keys.of(shape)[taken[shape]]
            taken[shape] += 1
        return EditFile(self.mode, entries, keys=keys)

    def save_edits(self, path: str | os.PathLike) -> None:
        """Write every shape's edits as one JSON edit file, atomically (version 2; version 3
        when edits hold keys)."""
        self.edit_file().save(path)

    def load_edits(self, path: str | os.PathLike) -> None:
        """Replace all edits by an edit file's (checked against the scene's shapes first).

        Version 1 files (no shape ids) edit the default shape.
        """
        loaded = EditFile.load(path)
        if loaded.version == 1 and len(self.shapes) > 1 and not self._shape_named:
            raise ShadeEditError(
                f"{path} is a version 1 edit file (no shape ids) and the scene has several"
                f" editable shapes ({', '.join(self.shapes)}): name one (--shape / shape=)")
        history = []
        for i, (shape, _) in enumerate(loaded.entries):
            try:
                history.append(self.editable(shape).id)
            except ShadeEditError as e:
                raise ShadeEditError(f"{path}: edit {i + 1}: {e}") from None
        stacks: dict[str, list[Drag]] = {}
        for shape in self.shapes:  # all of a shape's edits snapped in one query
            mine = [i for i, s in enumerate(history) if s == shape]
            try:
                stacks[shape] = self.shapes[shape].snap_all(
                    [loaded.entries[i][1] for i in mine], numbers=[i + 1 for i in mine])
            except ShadeEditError as e:
                raise ShadeEditError(f"{path}: {e}") from None
        keys: dict[str, dict] = {s: {} for s in self.shapes}
        for i, k in loaded.keys.items():
            shape = history[i]
            keys[shape][history[:i].count(shape)] = k
        self.mode = loaded.mode
        for shape, drags in stacks.items():
            self.shapes[shape].edits = Edits(drags, loaded.mode)
        self._history, self._redo_history = history, []
        self._keys.replace_all(keys)
        self._show(None)

    # ----------------------------------------------------------- cameras
    @property
    def sensor(self) -> mi.Sensor:
        return self.cameras.sensor

    @property
    def resolution(self) -> tuple[int, int]:
        """The scene film's (width, height)."""
        return self.cameras.resolution

    def center(self, shape: str | None = None) -> np.ndarray:
        """World-space centre of an editable shape's bounds (of the scene's, without one)."""
        if shape is None and self.default_shape is None:
            bb = self.scene.bbox()
            return (np.array(bb.min, np.float64) + np.array(bb.max, np.float64)) / 2
        return self.editable(shape).bbox_center()

    def camera(self, resolution=None, azimuth: float = 0.0, elevation: float = 0.0,
               alpha: bool = False, center=None, base=None) -> mi.Sensor:
        """The scene's camera at ``resolution``, orbited about ``center`` (world; default:
        the default shape's centre) by ``azimuth`` about its up axis and ``elevation``
        (degrees). ``base`` (4x4) replaces the scene camera's placement before the orbit.
        With ``alpha``, its film also records coverage (RGBA).

        Raises
        ------
        ShadeEditError
            Naming the argument: a ``resolution`` that is not two integers or is over the
            size limits (:data:`~mi_shadeedit.fileio.MAX_SIDE`, ``MAX_PIXELS``; the scene's
            own size too), a non-finite angle, a ``center`` that is not 3 numbers, a ``base``
            that is not a finite 4x4 matrix.
        """
        from .cameras import checked_resolution

        if resolution is not None:
            resolution = checked_resolution(resolution, "resolution")
        azimuth = number(azimuth, "azimuth")
        elevation = number(elevation, "elevation")
        alpha = _flag(alpha, "alpha")
        if center is not None:
            center = point3(center, "center")
        if base is not None:
            base = _matrix4(base, "base")
        if center is None and (azimuth or elevation):
            center = self.center()
        return self.cameras.camera(resolution, azimuth, elevation, alpha, center, base)

    def pick(self, x: float, y: float, resolution=None, nearest: bool = False,
             sensor: mi.Sensor | None = None, shape: str | None = None) -> Pick | None:
        """The editable surface point under pixel (x, y), or None if there is none.

        With ``shape``, only that shape counts. With ``nearest``, a miss gives the visible
        point nearest the pixel on screen instead (of ``shape``, else of any editable shape;
        past the silhouette: the silhouette; None only if it shows nowhere in the image).
        The pixel is one of ``sensor`` (default: the scene's camera at ``resolution``).
        """
        nearest = _flag(nearest, "nearest")
        sensor = self.camera(resolution) if sensor is None else _sensor(sensor)
        candidates = list(self.shapes.values()) if shape is None else [self.editable(shape)]
        hit = cast(self.scene, sensor, x, y, [s.shape for s in candidates])
        editable = next((s for s in candidates if s.shape is hit.shape), None)
        if editable is not None:
            p_world = hit.point
        elif nearest:
            found = nearest_on_screen(self.scene, sensor, x, y, [s.shape for s in candidates])
            if found is None:
                return None
            p_world, hit_shape = found
            editable = next(s for s in candidates if s.shape is hit_shape)
        else:
            return None
        p_obj = editable.to_object_point(p_world)
        point = editable.surface.project_np(p_obj[None])[0]
        return Pick(editable.id, tuple(float(v) for v in point))

    # --------------------------------------------------------- rendering
    def render(
        self,
        spp: int | None = None,
        resolution=None,
        seed: int = 0,
        sensor: mi.Sensor | None = None,
        progress: bool = False,
        background=None,
        passes: bool = False,
    ) -> np.ndarray:
        """Render the current edits; returns an ``(H, W, 3)`` float32 array.

        With ``progress``, renders in passes and shows a tqdm bar for renders over about a
        second (see :func:`~mi_shadeedit.rendering.render_passes`); ``passes`` renders in
        the same passes without a bar (Ctrl-C takes effect within about a second; the
        image is the one ``progress`` gives, bit for bit). ``background`` (a grey
        level or an RGB triple, linear) fills what no ray hits, blended by coverage at the
        silhouette; the light in the scene is unchanged.
        """
        from .rendering import render_passes
        from .values import MAX_SPP

        back = None if background is None else check_background(background)
        progress = _flag(progress, "progress")
        passes = _flag(passes, "passes")
        if sensor is None:
            sensor = self.camera(resolution, alpha=back is not None)
        else:
            from .cameras import checked_resolution

            checked_resolution(_sensor(sensor).film().crop_size(), "sensor's film size")
        if back is not None and sensor.film().base_channels_count() != 4:
            raise ShadeEditError("background needs a sensor with an RGBA film (camera(alpha=True))")
        # The scene's own sample count (cameras made at another size have a default one).
        spp = self.sensor.sampler().sample_count() if spp is None else spp
        spp = number(spp, "spp", lo=1, hi=MAX_SPP, integer=True)
        seed = number(seed, "seed", lo=0, hi=2**32 - 1, integer=True)
        self.settle()
        if not (progress or passes) or spp == 1:
            image = np.array(mi.render(self.scene, sensor=sensor, spp=spp, seed=seed,
                                       integrator=self.integrator))
        else:
            image = render_passes(self.scene, sensor, spp, seed, progress=progress,
                                  integrator=self.integrator)
        if not np.isfinite(image).all():
            raise ShadeEditError("the render produced NaN or Inf values; nothing was written")
        if back is not None:
            # RGB misses contribute nothing (premultiplied); alpha is the covered fraction.
            image = image[..., :3] + (1 - image[..., 3:4]) * back
        return image[..., :3].astype(np.float32)  # an RGBA sensor without a background


def _load_message(e: Exception, path: Path, params: dict | None = None) -> str:
    """Mitsuba's load error in a user's words: the file named once, typos in scene parameters
    (``-D`` on the command line, keywords in Python) said plainly, as ``name=value``."""
    message = mitsuba_message(e)
    message = re.sub(r"Error while loading \S+ \((line \d+, col \d+)\):", r"\1:", message)
    message = message.replace(str(path.resolve()), path.name)
    # A value Mitsuba cannot read: name the parameter, not only the scene's line.
    for k, v in (params or {}).items():
        if "parse" in message and f'"{v}"' in message:
            return f"the scene parameter {k}={v} is not a valid value: {message}"
    unused = re.findall(r"\$(\w+)=(\S*)", message) if "unused parameters" in message else []
    if unused:
        names = ", ".join(f"{k}={v}" for k, v in unused)
        known = _defaults_of(path)
        if not known:
            return f"the scene has no <default> parameter for {names}"
        close = [m for k, _ in unused for m in difflib.get_close_matches(k, known, n=1)]
        hint = f"did you mean {', '.join(dict.fromkeys(close))}? " if close else ""
        return (f"the scene has no <default> parameter for {names} ({hint}its parameters:"
                f" {', '.join(known)})")
    # A value Mitsuba read but refused ("exponent must be >= 0", "must have 3 elements"): the
    # parameters the failing element uses, as the user gave them (Mitsuba names its own).
    where = re.search(r"line (\d+), col \d+", message)
    line = None if where is None else int(where.group(1))
    given = _parameters_used(path, line, params or {})
    if not given:
        return message
    lead = "the scene parameters given:" if line is None else "from the scene parameter"
    return f"{message} ({lead} {', '.join(given)})"


def _parameters_used(path: Path, line: int | None, params: dict) -> list[str]:
    """``name=value`` of the given scene parameters that the scene's element starting on
    ``line`` uses (in it or in what it holds); with no line, all that were given but
    ``width`` and ``height``."""
    import xml.parsers.expat

    given = {k: v for k, v in params.items() if k not in ("width", "height")}
    if not given:
        return []
    if line is None:
        return [f"{k}={_value_text(v)}" for k, v in given.items()]
    used: set[str] = set()
    depth = [0]  # the element's depth while inside it, else 0
    parser = xml.parsers.expat.ParserCreate()

    def start(_name, attributes):
        if depth[0]:
            depth[0] += 1
        elif parser.CurrentLineNumber == line:
            depth[0] = 1
        if depth[0]:
            for value in attributes.values():
                used.update(re.findall(r"\$(\w+)", value))

    def end(_name):
        if depth[0]:
            depth[0] -= 1

    parser.StartElementHandler, parser.EndElementHandler = start, end
    try:
        parser.Parse(path.read_bytes(), True)
    except (OSError, xml.parsers.expat.ExpatError):
        return []
    return [f"{k}={_value_text(v)}" for k, v in given.items() if k in used]


def _value_text(value) -> str:
    """A scene parameter's value as the user wrote it (a sequence as ``1,2,3``)."""
    if isinstance(value, (list, tuple)):
        return ",".join(str(v) for v in value)
    return str(value)


def _shown(path: Path) -> str:
    """A scene's path as a message shows it: a bundled scene by its name, not the folder it
    was installed in."""
    from .scenes_path import scenes_folder

    try:
        if path.resolve().parent == scenes_folder().resolve():
            return f"{path.name} (bundled)"
    except OSError:
        pass
    return str(path)


def _defaults_of(path: Path) -> list[str]:
    """The names of the ``<default>`` parameters a scene file declares (none if unreadable)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return []
    return list(dict.fromkeys(d.get("name") for d in root.iter("default") if d.get("name")))


def _scene_file(scene) -> Path:
    """A scene path, or the name of a bundled scene (``sphere``, ``spot.xml``)."""
    from .values import file_path

    path = file_path(scene, "scene_path")
    if path.is_file():
        return path
    if path.is_dir():
        raise ShadeEditError(f"scene_path {path} is a folder; give a scene file (.xml) in it")
    try:
        from .scenes_path import bundled_scene

        return bundled_scene(str(scene))
    except ImportError:
        pass
    raise ShadeEditError(f"scene file not found: {path}")


def _order(scene: mi.Scene, editable: EditableShape) -> int:
    """Position of a shape in the scene (editable shapes are listed in scene order)."""
    for i, s in enumerate(scene.shapes()):
        if s is editable.shape:
            return i
    return len(scene.shapes())


def _check_kernel_args(kernel_args: dict, method: str) -> None:
    """Refuse keyword arguments a drag does not take, naming them (not Python's TypeError)."""
    unknown = [k for k in kernel_args if k not in KERNEL_ARGS]
    if unknown:
        raise ShadeEditError(
            f"{method}() got unknown keyword argument(s) {', '.join(map(repr, unknown))};"
            f" a drag takes {', '.join(KERNEL_ARGS)}")


def _flag(value, what: str) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ShadeEditError(f"{what} must be True or False, got {show(value)}")
    return bool(value)


def _pixel(value, what: str) -> tuple[float, float]:
    """A pixel position (x, y): two finite numbers."""
    if isinstance(value, str | bytes) or not isinstance(value, list | tuple | np.ndarray):
        raise ShadeEditError(f"{what} must be a pixel (x, y), got {show(value)}")
    if len(value) != 2:
        raise ShadeEditError(f"{what} must be a pixel (x, y): 2 numbers, got {len(value)}")
    return tuple(float(number(v, f"{what}[{i}]")) for i, v in enumerate(value))


def _matrix4(value, what: str) -> np.ndarray:
    """A finite 4x4 matrix (16 numbers in rows are taken too)."""
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShadeEditError(f"{what} must be a 4x4 matrix of numbers, got {show(value)}") \
            from None
    if m.shape not in ((4, 4), (16,)):
        raise ShadeEditError(f"{what} must be a 4x4 matrix, got shape {m.shape}")
    if not np.isfinite(m).all():
        raise ShadeEditError(f"{what} must be finite (it holds NaN or Inf)")
    return m.reshape(4, 4)


def _sensor(value) -> mi.Sensor:
    if not isinstance(value, mi.Sensor):
        raise ShadeEditError(f"sensor must be a Mitsuba sensor (e.g. session.camera(...)), got"
                             f" {type(value).__name__}")
    return value


def check_background(value) -> np.ndarray:
    """A background colour: a finite, non-negative grey level or RGB triple."""
    try:
        rgb = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).astype(np.float32)
    except (TypeError, ValueError):
        raise ShadeEditError(f"background must be a number or 3 numbers, got {value!r}") from None
    if not (np.isfinite(rgb).all() and (rgb >= 0).all()):
        raise ShadeEditError(f"background must be finite and >= 0, got {rgb.tolist()}")
    return rgb
