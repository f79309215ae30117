"""One editable shape of a scene: its surface, its edit stack, and writing the edit's data.

A mesh gets two per-vertex attributes (world space) that the ``shadeedit`` BSDF reads: the
normal and the position at each vertex's lookup point L(X). The Session adds them to the
loaded mesh itself, so any mesh file (OBJ, PLY, serialized) is editable. Mitsuba's analytic
``sphere`` has no vertices: its lookup is evaluated exactly per shading point by the BSDF
(:class:`~mi_shadeedit.edits.analytic.AnalyticLookup`).
"""

from __future__ import annotations

import time

import drjit as dr
import mitsuba as mi
import numpy as np

from .bsdf import EDITED_ATTRIBUTE, NORMAL_ATTRIBUTE, POSITION_ATTRIBUTE
from .buffers import aligned, dr_float, dr_float_as_is, dr_uint32, host_view
from .edits import Drag, Edits, LookupField
from .edits.field import changed_rows
from .edits.lattice import Lattice
from .errors import ShadeEditError
from .geometry import Sphere, Surface, SurfacePoints
from .loading import ShapeInfo

#: A mesh whose vertices lie this close (relative) to a sphere, with radial normals, is
#: edited as that sphere: the paper's parameterised surface, projected exactly.
SPHERE_FIT_TOLERANCE = 1e-5


def fit_sphere(positions: np.ndarray, normals: np.ndarray | None) -> Sphere | None:
    """The sphere a mesh samples (vertices on it, normals radial), or None."""
    if len(positions) < 4:
        return None
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    c = (lo + hi) / 2
    d = np.linalg.norm(positions - c, axis=1)
    r = float(d.mean())
    if not (r > 0 and np.abs(d - r).max() <= SPHERE_FIT_TOLERANCE * r):
        return None
    if normals is not None:
        radial = (positions - c) / r
        if np.abs(np.einsum("ij,ij->i", radial, normals) - 1).max() > 1e-3:
            return None
    return Sphere(tuple(float(x) for x in c), r)


def file_has_normals(filename) -> bool | None:
    """Whether a mesh file stores vertex normals (None: not a format this can tell)."""
    path = str(filename)
    try:
        with open(path, "rb") as f:
            if path.lower().endswith(".obj"):
                return any(line.startswith(b"vn ") for line in f)
            if path.lower().endswith(".ply"):
                header = f.read(4096).split(b"end_header")[0]
                return b" nx" in header
    except OSError:
        return None
    return None


def vertex_normals(world: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(V, 3)`` float32 unit vertex normals by Mitsuba's rule, the same in every run.

    Mitsuba's ``Mesh::recompute_vertex_normals`` adds each face's angle-weighted unit normal
    into its corners with parallel float atomics: on a large mesh the order of the additions,
    and so the last bits, change from run to run (3 of 20 updates at 81,920 faces, on 2
    threads), and a frame rendered twice, or by two processes, would differ. Here the
    faces' shares are one Dr.Jit kernel, as Mitsuba's, and their sums numpy's, in face order.
    A vertex no face uses gets +z.
    """
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    n_v = len(world)
    if not len(faces):
        return np.tile(np.float32([0, 0, 1]), (n_v, 1))
    p = mi.Point3f(*(dr_float(world[:, i]) for i in range(3)))
    c = [dr.gather(mi.Point3f, p, dr_uint32(faces[:, k])) for k in range(3)]
    e = [c[1] - c[0], c[2] - c[1], c[0] - c[2]]  # edge k leaves corner k
    n = dr.cross(e[0], -e[2])
    area2 = dr.norm(n)
    n = dr.select(area2 > 0, n / area2, 0.0)  # degenerate faces add nothing
    # Corner k's angle, between edge k and edge k - 1 reversed (atan2: exact for slivers).
    share = [n * dr.atan2(area2, -dr.dot(e[k], e[k - 1])) for k in range(3)]
    corners = faces.T.ravel()
    weights = np.concatenate([np.asarray(s, np.float64).T for s in share])
    total = np.stack([np.bincount(corners, weights[:, i], minlength=n_v) for i in range(3)],
                     axis=1)
    length = np.linalg.norm(total, axis=1, keepdims=True)
    out = np.divide(total, length, out=np.tile([0.0, 0.0, 1.0], (n_v, 1)), where=length > 0)
    return out.astype(np.float32)


def seam_welded_normals(world: np.ndarray, faces: np.ndarray, normals: np.ndarray
                        ) -> np.ndarray:
    """Vertex normals, with the copies of a vertex split at a UV seam sharing one.

    Mitsuba computes the normals of a mesh whose file has none *after* splitting vertices at
    UV seams, so the two copies of a seam vertex get different normals (up to 45 degrees
    apart on Spot): a visible line. Their normal becomes the angle-weighted one (Mitsuba's
    own rule) over all the faces at that position; every other vertex keeps its
    normal bit for bit.
    """
    from .geometry.topology import angle_weighted_normals, weld

    unique, index = weld(world)
    copies = np.bincount(index, minlength=len(unique))
    seam = copies[index] > 1
    out = np.array(normals, np.float64)
    if seam.any():
        welded = angle_weighted_normals(unique, index[faces])
        out[seam] = welded[index[seam]]
    return out


def _one_copy(values: np.ndarray, other: np.ndarray | None) -> np.ndarray:
    """``other`` where it holds the same values (read-only from here on), else ``values``."""
    if other is not None and np.array_equal(values, other):
        other.flags.writeable = False
        return other
    return values


#: Rows at a time for the whole-mesh steps at load (bounded temporaries at any size).
ROWS = 1 << 16


def _transform(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ m[:3, :3].T + m[:3, 3]


def _transform_own(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """:func:`_transform` of float64 points that the caller owns and gives up (overwritten).

    With the identity (most shapes), the same values in place, without the product's two
    temporaries (24 MB each at 1e6 vertices): x * 1 + y * 0 + z * 0 + 0 is x, and a zero
    becomes +0 as it does there.
    """
    if p.dtype == np.float64 and np.array_equal(m, np.eye(4)):
        return np.add(p, 0.0, out=p)
    return _transform(m, p)


def _normalize(v: np.ndarray) -> np.ndarray:
    # A block of rows at a time: each row on its own, so the same values as one pass, with
    # a block's temporaries (they were 56 MB at 1e6 vertices).
    out = np.zeros_like(v)
    for at in range(0, len(v), ROWS):
        part = v[at:at + ROWS]
        n = np.linalg.norm(part, axis=1, keepdims=True)
        np.divide(part, n, out=out[at:at + ROWS], where=n > 0)
    return out


class EditableShape:
    """A shape with a ``shadeedit`` material that takes edits.

    Attributes
    ----------
    id
        The shape's id (edit files name it).
    shape
        The Mitsuba shape.
    edits
        Its edit stack.
    to_world
        Object-to-world 4x4 matrix: edit points are object-space points.
    """

    def __init__(self, info: ShapeInfo, shape: mi.Shape, mode: str):
        self.id = info.id
        self.shape = shape
        self.to_world = np.asarray(info.to_world, np.float64)
        det = np.linalg.det(self.to_world[:3, :3])
        if not (np.isfinite(self.to_world).all() and abs(det) > 1e-12):
            raise ShadeEditError(f"shape {self.id!r}: its to_world is not invertible")
        self.to_object = np.linalg.inv(self.to_world)
        self._normal_to_world = np.linalg.inv(self.to_world[:3, :3])  # n_w = n @ inv(M)
        self.edits = Edits(mode=mode)
        #: The stack on show when it is not ``edits`` itself: the edits at a frame of a shot
        #: (their keys interpolated, :meth:`Session.show_frame`).
        self.shown: list | None = None
        self._surface: Surface | None = None
        #: Seconds the first use spent preparing the surface (acceleration structure).
        self.prepare_seconds = 0.0

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.id!r}, {len(self.edits)} edits)"

    # ------------------------------------------------------------ interface
    @property
    def surface(self) -> Surface:
        """The object-space surface edits project onto (built on first use)."""
        if self._surface is None:
            start = time.perf_counter()
            self._surface = self._make_surface()
            self.prepare_seconds = time.perf_counter() - start
        return self._surface

    def _make_surface(self) -> Surface:
        raise NotImplementedError

    def bbox_center(self) -> np.ndarray:
        """World-space centre of the shape's bounding box (the editor orbits about it)."""
        bb = self.shape.bbox()
        return (np.array(bb.min, np.float64) + np.array(bb.max, np.float64)) / 2

    def to_object_point(self, p_world) -> np.ndarray:
        return _transform(self.to_object, np.asarray(p_world, np.float64).reshape(-1, 3))[0]

    def snap(self, edit):
        """``edit`` with its points snapped onto this shape's surface (checked)."""
        return edit.on(self.surface)

    def snap_all(self, edits, numbers=None) -> list:
        """:meth:`snap` for many edits in one query (errors say "edit N", N from
        ``numbers``)."""
        from .edits import snap_edits

        return snap_edits(edits, self.surface, numbers)

    def make_drag(self, source, target, **kernel_args) -> Drag:
        """A drag on this shape, snapped; its default radius is three times its length along
        the surface (on a sphere, in space)."""
        from .edits.drag import DEFAULT_RADIUS_FACTOR

        a, b = Drag(source, target).on(self.surface).points()
        if kernel_args.get("radius") is None:
            length = self.surface.drag_length(a, b)
            if not np.isfinite(length):
                raise ShadeEditError(
                    f"shape {self.id!r}: the drag's target cannot be reached along the surface"
                    " from its source: it is on another part of the mesh, or beyond what one"
                    " chart around the source covers (past a hole, on the far side); an edit"
                    " moves shading along the surface, so drag a shorter way")
            # (A drag shorter than a millionth of the object, a click, gets that radius, not
            # one of 1e-16 from the projection's rounding.)
            kernel_args["radius"] = max(DEFAULT_RADIUS_FACTOR * length, 1e-6 * self.surface.size)
        return Drag(a, b, **kernel_args)

    @property
    def shown_drags(self) -> list:
        """The edits on show (oldest first)."""
        return self.edits.drags if self.shown is None else self.shown

    def apply(self, params) -> None:
        """Write the data of the current edit stack into the scene parameters."""
        raise NotImplementedError


class EditableMesh(EditableShape):
    """A triangle mesh: per-vertex looked-up normals and positions, as mesh attributes."""

    def __init__(self, info: ShapeInfo, shape: mi.Mesh, mode: str, params):
        super().__init__(info, shape, mode)
        prefix = self._prefix(params)
        self.key_normal = f"{prefix}{NORMAL_ATTRIBUTE}"
        self.key_position = f"{prefix}{POSITION_ATTRIBUTE}"
        self.key_edited = f"{prefix}{EDITED_ATTRIBUTE}"
        # World positions as Mitsuba holds them (float32; 12 MB at 1e6 vertices): float64
        # where arithmetic needs them, which holds the same values.
        # (Read-only views of Mitsuba's own buffers on the CPU: positions, normals and faces
        # are 48 bytes a vertex that it holds anyway.)
        world32 = host_view(params[f"{prefix}vertex_positions"], np.float32, 3)
        world = world32.astype(np.float64)
        # int32 (24 MB at 1e6 vertices, not 48): the index arithmetic that could overflow it
        # (edge keys) widens first; a mesh surface keeps checked int64 copies of its own.
        self.faces = host_view(params[f"{prefix}faces"],
                               np.int32 if len(world32) < 2**31 else np.int64, 3)
        if f"{prefix}vertex_normals" in params and shape.has_vertex_normals():
            n_world = np.array(params[f"{prefix}vertex_normals"], np.float64).reshape(-1, 3)
        else:
            n_world = None  # flat-shaded: the surface computes vertex normals
        #: Object-space vertex positions X and normals (the shape's own).
        self.rest = _transform_own(self.to_object, world)
        del world  # the rest positions themselves where the transform is the identity
        self.rest_normals = (None if n_world is None
                             else _normalize(n_world @ self.to_world[:3, :3]))
        #: World normals as Mitsuba loaded them from the file (another renderer loading the
        #: file gets these: a baked normal map is relative to their frame).
        self.loaded_normals = (None if n_world is None
                               else host_view(params[f"{prefix}vertex_normals"], np.float32, 3))
        if (n_world is not None and "filename" in info.props and len(self.faces)
                and file_has_normals(info.props["filename"]) is False
                and np.isfinite(world32).all()):
            # Mitsuba computed these normals, on the seam-split mesh: the same rule summed in a
            # fixed order (Mitsuba's atomics change the last bits from run to run), with the
            # seam copies welded; shaded with from the start, edited or not. The mesh's own
            # normals (its shading frame, the hemisphere tests) become those too.
            world = world32.astype(np.float64)  # Mitsuba's values (zeros keep their sign)
            own = vertex_normals(world, self.faces)
            welded = seam_welded_normals(world, self.faces, own)
            self.welds_seams = not np.array_equal(welded, own)
            n_new = welded.astype(np.float32)  # unit: Mitsuba's rule, or the welded one
            if not np.array_equal(n_new, n_world.astype(np.float32)):
                params[self.key_normal] = dr_float(n_new)
                params[f"{prefix}vertex_normals"] = dr_float(n_new)
                params.update()
                n_world = np.array(params[f"{prefix}vertex_normals"], np.float64).reshape(-1, 3)
                self.rest_normals = _normalize(n_world @ self.to_world[:3, :3])
        # The attributes as added (the shape's own values): unmoved vertices keep them bit
        # for bit, so undoing every edit restores the unedited image exactly.
        # (One copy of arrays that hold the same values: 12 MB each at 1e6 vertices.)
        self._own_normal = _one_copy(host_view(params[self.key_normal], np.float32, 3),
                                     self.loaded_normals)
        self._own_position = _one_copy(host_view(params[self.key_position], np.float32, 3),
                                       world32)
        self._field: LookupField | None = None
        self._written: tuple | None = None
        self._moved = np.zeros(len(self.rest), bool)  # vertices whose lookup is not X
        # What was written last (object space, and world float32 as sent to Mitsuba): a move
        # rewrites only the rows that changed.
        self._last = None  # the LookupField state written last
        self._world: tuple[np.ndarray, np.ndarray] | None = None
        #: The sample lattices of the stack shown (object space), and recent stacks' ones.
        self.lattice = Lattice.empty()
        self._lattice_key: tuple = ()
        #: Faces that show the vertex attributes instead of their lattice (a drag moving).
        self._fallback = np.zeros(0, np.int64)
        #: Where this mesh's records start in its material's table (set by the Session).
        self.record_base = 0
        #: Whether the lattice changed since the Session last built the material's tables.
        self.lattice_changed = False
        #: World positions of the pose on show, as the material's tables are made from them
        #: (float32 at rest: Mitsuba's own).
        self._world_positions = world32  # the attributes' array itself where they are equal
        n_rest = None if n_world is None else _one_copy(n_world.astype(np.float32),
                                                        self.loaded_normals)
        self._rest_world = (world32, n_rest)
        self._face_moved = np.zeros(len(self.faces), bool)
        self._vertex_faces = None
        #: Whether another pose than the rest is on show (:meth:`show_pose`).
        self.posed = False

    #: Whether Mitsuba's normals of a seam-split mesh were welded at load (and in every pose).
    welds_seams = False

    def _prefix(self, params) -> str:
        for key in params.keys():
            if key.endswith(".vertex_positions"):
                _, _, node, _ = params.properties[key]
                if node is self.shape:
                    return key[: -len("vertex_positions")]
        raise ShadeEditError(f"shape {self.id!r} exposes no vertex positions")

    @staticmethod
    def add_attributes(shape: mi.Mesh) -> None:
        """Give the mesh the two attributes the BSDF reads, holding the unedited values."""
        params = mi.traverse(shape)
        p = np.array(params["vertex_positions"], np.float32)
        if "vertex_normals" in params and shape.has_vertex_normals():
            n = np.array(params["vertex_normals"], np.float32)
        else:
            n = np.zeros_like(p)  # zero: the BSDF keeps the shape's own (flat) normal
        for name, values in ((NORMAL_ATTRIBUTE, n), (POSITION_ATTRIBUTE, p)):
            if not shape.has_attribute(name):
                shape.add_attribute(name, 3, values)
        if not shape.has_attribute(EDITED_ATTRIBUTE):
            shape.add_attribute(EDITED_ATTRIBUTE, 1, np.zeros(shape.face_count(), np.float32))

    def _make_surface(self) -> Surface:
        from .geometry.mesh import MeshSurface

        if len(self.rest) == 0 or len(self.faces) == 0:
            raise ShadeEditError(f"shape {self.id!r} is an empty mesh: nothing to edit")
        if not np.isfinite(self.rest).all():
            raise ShadeEditError(f"shape {self.id!r} has NaN or Inf vertex positions")
        sphere = fit_sphere(self.rest, self.rest_normals)
        if sphere is not None:
            if self.rest_normals is None:
                self.rest_normals = sphere.normal(SurfacePoints(self.rest))
            return sphere
        surface = MeshSurface(self.rest, self.faces, self.rest_normals, name=self.id)
        # The surface's checked copies hold the same values: keep those, not two of each
        # (72 bytes a vertex and a face more: 70 MB at 1e6 vertices).
        self.rest, self.faces = surface.positions, surface.faces
        self.rest_normals = surface.normals
        return surface

    @property
    def field(self) -> LookupField:
        if self._field is None:
            surface = self.surface
            if hasattr(surface, "vertex_points"):
                rest = surface.vertex_points()
            else:  # a sphere: the vertices themselves, read-only (not a copy: 24 MB at 1e6)
                p = self.rest.view()
                p.flags.writeable = False
                rest = SurfacePoints(p)
            self._field = LookupField(surface, rest, self.rest_normals, self.faces)
        return self._field

    def apply(self, params, exact: bool = True) -> bool:
        """Write the lookup of the current stack; returns whether anything changed (fast:
        the faces the newest edit reaches may show their corners' interpolation)."""
        if self.posed:
            self.show_rest(params)
        drags = self.shown_drags
        key = (self.edits.mode, *drags, exact)
        if key == self._written:
            return False
        state = self.field.state(drags, self.edits.mode, exact)
        rest = self.field.rest.p
        if self._last is None:
            self._last = self.field.state((), self.edits.mode)
            self._world = (self._own_position, self._own_normal)  # copied when written
            self._moved = np.zeros(len(rest), bool)
        # Which rows to rewrite: from how the two states were made (a drag in progress: the
        # vertices either move reached), else by comparing every row.
        rows = changed_rows(self._last, state)
        if rows is None:
            p, n = state.p, state.n
            last_p, last_n = self._last.p, self._last.n
            rows = np.flatnonzero(np.any(p != last_p, axis=1) | np.any(n != last_n, axis=1))
        if len(rows):
            # A fresh aligned copy of what Dr.Jit reads, the rows rewritten, handed to it as
            # it is: the arrays it reads are the only copy kept (no mirror beside them: 24 MB
            # at 1e6 vertices), and are never written once handed.
            p_world, n_world = (aligned(a) for a in self._world)
            # Vertices back at rest get the shape's own values bit for bit. (The rows only:
            # a state may hold only those, on its base's values.)
            p_rows, n_rows = state.take(rows)
            moved = np.any(p_rows != rest[rows], axis=1)
            go, back = rows[moved], rows[~moved]
            p_world[go] = _transform(self.to_world, p_rows[moved])
            n_world[go] = _normalize(n_rows[moved] @ self._normal_to_world)
            if len(back):
                p_world[back] = self._own_position[back]
                n_world[back] = self._own_normal[back]
            params[self.key_normal] = dr_float_as_is(n_world)
            params[self.key_position] = dr_float_as_is(p_world)
            self._world = (p_world, n_world)
            changed = rows[moved != self._moved[rows]]
            self._moved[rows] = moved
            if len(changed):
                faces = self._faces_of(changed)
                self._face_moved[faces] = self._moved[self.faces[faces]].any(axis=1)
        self._last = state
        self._written = key
        lattice, fallback = self.lattice, len(self._fallback)
        self._apply_lattice(state, exact)
        return (bool(len(rows)) or self.lattice is not lattice
                or len(self._fallback) != fallback)

    # ---------------------------------------------------------------- poses
    def pose_normals(self, params, world: np.ndarray) -> np.ndarray | None:
        """World vertex normals of this mesh with world ``positions``: Mitsuba's rule, summed
        in a fixed order (:func:`vertex_normals`), seams welded as at load; None for a
        flat-shaded mesh. Leaves those positions set."""
        prefix = self.key_normal[: -len(NORMAL_ATTRIBUTE)]
        params[f"{prefix}vertex_positions"] = dr_float(world)
        params.update()
        if self._rest_world[1] is None:
            return None
        n = vertex_normals(world, self.faces)  # Mitsuba's rule, the same in every run
        if self.welds_seams:
            n = seam_welded_normals(world, self.faces, n)
        return n

    def show_pose(self, params, world: np.ndarray, normals: np.ndarray | None,
                  located, write_positions: bool = True) -> None:
        """Show the mesh in another pose with the shown stack's lookup carried there.

        ``world``: ``(V, 3)`` the pose's world vertex positions; ``normals``: its unit world
        vertex normals (None: flat-shaded); ``located``: the shown stack's lookup located
        on the rest pose (:func:`~mi_shadeedit.edits.carry.locate`); ``write_positions``
        false: :meth:`pose_normals` set them already. The Session writes the material's
        tables next (:meth:`Session._write_lattices`).
        """
        from dataclasses import replace

        from .edits.carry import carry

        prefix = self.key_normal[: -len(NORMAL_ATTRIBUTE)]
        flat = normals is None
        rest_world = np.asarray(self._rest_world[0], np.float64)
        if flat:  # no per-pose normals to blend: the face normals of the pose
            from .geometry.mesh import area_weighted_normals

            normals = _normalize(area_weighted_normals(world, self.faces))
        # Carried in world space: Mitsuba blends its world vertex normals.
        vp, vn, sp, sn = carry(located, self.faces, rest_world, world, normals,
                               self._normal_to_world)
        m = located.moved
        p_world = world.astype(np.float32)
        n_world = np.zeros_like(p_world) if flat else normals.astype(np.float32)
        p_world[m], n_world[m] = vp, vn
        lattice = located.lattice
        if lattice.samples:  # the material's tables take object-space samples
            lattice = replace(lattice, p=_transform(self.to_object, sp),
                              n=_normalize(sn @ self.to_world[:3, :3]))
        if write_positions:
            params[f"{prefix}vertex_positions"] = dr_float(world)
        if not flat:
            params[f"{prefix}vertex_normals"] = dr_float(normals)
        params[self.key_position] = dr_float(p_world)
        params[self.key_normal] = dr_float(n_world)
        self._world_positions = np.asarray(world, np.float64)
        self._face_moved = m[self.faces].any(axis=1)
        self._set_lattice(("pose", id(located), id(world)), lattice, np.zeros(0, np.int64))
        self.lattice_changed = True
        self.posed = True

    def show_rest(self, params) -> None:
        """Back to the rest pose (the next :meth:`apply` writes the stack's lookup there)."""
        prefix = self.key_normal[: -len(NORMAL_ATTRIBUTE)]
        world, normals = self._rest_world
        params[f"{prefix}vertex_positions"] = dr_float(world)
        if normals is not None:
            params[f"{prefix}vertex_normals"] = dr_float(normals)
        self._world_positions = world
        self._written = self._last = self._world = None
        self._moved = np.zeros(len(self.rest), bool)
        self._face_moved = np.zeros(len(self.faces), bool)
        self._set_lattice((), Lattice.empty(), np.zeros(0, np.int64))
        self.lattice_changed = True
        self.posed = False

    # -------------------------------------------------------------- lattices
    #: A drag in progress that reaches at most this many faces through the vertices it moves
    #: gets its lattices at once: one that moves no vertex would show nothing until it rests.
    #: Any other shows its vertices' interpolation while it moves (a drag's first frame is
    #: then a move's cost, not a refinement's: ~20 ms more on the demo's sphere).
    SMALL_REACH = 0

    def _faces_of(self, vertices: np.ndarray) -> np.ndarray:
        """The faces using any of the mesh's own ``vertices``."""
        if self._vertex_faces is None:
            # The faces at each vertex, by scipy's counting sort of the corners (int32): half
            # the temporaries of an argsort (77 MB, not 153, at 1e6 vertices, once).
            from scipy.sparse import csr_array

            n_faces = len(self.faces)
            # int32 corners where they fit (a mesh surface's faces are int64: scipy would
            # keep int64 indices, 53 MB and not 27 at 1e6 vertices).
            index = np.int32 if max(len(self.rest), 3 * n_faces) < 2**31 else np.int64
            at = csr_array((np.ones(3 * n_faces, bool),
                            (self.faces.ravel().astype(index, copy=False),
                             np.repeat(np.arange(n_faces, dtype=index), 3))),
                           shape=(len(self.rest), n_faces))
            self._vertex_faces = (at.indices, at.indptr)
        from .geometry.topology import _ranges

        faces, start = self._vertex_faces
        first = start[vertices]
        mask = np.zeros(len(self.faces), bool)
        mask[faces[_ranges(first, start[vertices + 1] - first)]] = True
        return np.flatnonzero(mask)

    def _apply_lattice(self, state, exact: bool) -> None:
        if state.key == ():
            self._set_lattice((), state.lattice, np.zeros(0, np.int64))
            return
        moving = None
        if not exact and not state.exact:
            moving = (self._faces_of(state.reached) if state.reached is not None
                      else np.arange(len(self.faces)))
            if len(moving) <= self.SMALL_REACH:
                state = self.field.state(self.shown_drags, self.edits.mode, exact=True)
        if state.exact:
            self._set_lattice(state.key, state.lattice, np.zeros(0, np.int64))
            return
        # A drag moving: the faces at the vertices it moves show the vertex attributes until
        # it rests; the others keep the lattices of the stack below it.
        base = self.field.state(self.shown_drags[:-1], self.edits.mode, exact=True)
        self._set_lattice(base.key, base.lattice, moving)

    def _set_lattice(self, key, lattice: Lattice, fallback: np.ndarray) -> None:
        if lattice is not self.lattice:
            self.lattice_changed = True
        self.lattice, self._lattice_key, self._fallback = lattice, key, fallback

    def lattice_tables(self, first_sample: int):
        """This mesh's records and samples for its material's tables (world space)."""
        from .lattices import records

        return records(self.lattice, self._world_positions, self.faces, self.to_world,
                       self._normal_to_world, first_sample)

    def face_flags(self) -> np.ndarray:
        """The face flags the material reads: 0 unedited, 1 the vertex attributes, 2 + k
        the material's k-th lattice record."""
        flags = self._face_moved.astype(np.float32)
        if len(self.lattice):
            flags[self.lattice.faces] = 2 + self.record_base + np.arange(len(self.lattice))
        if len(self._fallback):
            flags[self._fallback] = self._face_moved[self._fallback]
        return flags


class EditableSphere(EditableShape):
    """Mitsuba's analytic ``sphere``: the BSDF evaluates the lookup per shading point."""

    def __init__(self, info: ShapeInfo, shape: mi.Shape, mode: str, bsdf):
        super().__init__(info, shape, mode)
        from .edits.analytic import AnalyticLookup

        center = info.props.get("center", (0.0, 0.0, 0.0))
        radius = info.props.get("radius", 1.0)
        self._sphere = Sphere(tuple(float(x) for x in center), float(radius))
        self.lookup = AnalyticLookup(shape, self._sphere, self.to_world)
        bsdf.analytic.append(self.lookup)

    def _make_surface(self) -> Surface:
        return self._sphere

    def apply(self, params) -> None:
        self.lookup.set_edits(self.shown_drags, self.edits.mode)
