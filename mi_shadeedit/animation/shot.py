r"""A shot: a Session's scene frame by frame, with moving meshes, keyed edits and a camera path.

At frame f, for every editable shape:

1. the edits are those at f (:meth:`Session.edits_at`: keyed parameters interpolated);
2. a shape with a mesh sequence takes pose f, and the edits' lookup, computed once on the
   *rest* pose (the pose the edits were made on) and located there in surface coordinates,
   is carried to pose f (:mod:`~mi_shadeedit.edits.carry`): a gather, no new lookup;
3. the camera is placed by the path (the scene's own camera and film, moved).

Each frame renders with seed ``seed + f`` (modulo 2^32): a frame renders the same, bit for
bit, whichever process renders it and whatever was rendered before it. Frame to frame only
values change (positions, attributes, tables, the camera): no kernel is compiled again.

Examples
--------
>>> session = se.Session("figure.xml")            # the scene's mesh: the rest pose
>>> session.edit(...)                              # edits made at rest
>>> shot = Shot(session, MeshSequence.from_pattern("frames/body_####.ply"),
...             camera=CameraPath.turntable(90))
>>> image = shot.render(12, spp=64)
"""

from __future__ import annotations

from collections import OrderedDict

import mitsuba as mi
import numpy as np

from ..editable import EditableMesh, _normalize, _transform
from ..edits.carry import Located, locate, refine_for_poses, rigid_faces
from ..errors import ShadeEditError
from ..values import number, show
from .camera import CameraPath
from .sequence import MeshSequence

__all__ = ["Shot", "frame_seed"]

#: Rest poses further than this (relative to the mesh's size) from the scene's mesh are
#: another mesh: the edits were made on the scene's.
REST_TOLERANCE = 1e-5
#: Located lookups kept per shape (a keyed edit has one per distinct frame value).
LOCATED_CACHE = 8
#: Poses a lookup's sample lattices are checked in: the most different ones of the shot.
PROBE_POSES = 6
#: Vertices compared to choose them (a random subset of a large mesh).
PROBE_VERTICES = 4096


def frame_seed(seed: int, frame: int) -> int:
    """The sample seed of one frame of a shot rendered with ``seed``."""
    return (int(seed) + int(frame)) % 2**32


class Shot:
    """Frames of a Session's scene (see the module notes).

    Parameters
    ----------
    session
        The scene and its edits, made on the rest pose of each moving mesh.
    meshes
        A :class:`MeshSequence` for the default shape, or ``{shape id: MeshSequence}``;
        None: nothing moves.
    frames
        The shot's frame numbers (default: the sequences' frames; without sequences,
        frame 0 only).
    camera
        A :class:`CameraPath` (default: the scene's camera).
    rest
        The frame whose pose is the scene's mesh (default: each sequence's first frame).

    Raises
    ------
    ShadeEditError
        Naming the argument: a sequence for a shape that is not an editable mesh, one with
        another vertex count or other triangles than the scene's mesh, a rest pose that is
        not the scene's mesh, frames outside a sequence.
    """

    def __init__(self, session, meshes=None, frames=None, camera: CameraPath | None = None,
                 rest: int | None = None):
        self.session = session
        if isinstance(meshes, MeshSequence):
            meshes = {session.editable().id: meshes}
        if meshes is None:
            meshes = {}
        if not isinstance(meshes, dict):
            raise ShadeEditError(f"meshes must be a MeshSequence or {{shape id: MeshSequence}},"
                                 f" got {show(meshes)}")
        self.meshes: dict[str, MeshSequence] = {}
        for shape, seq in meshes.items():
            editable = session.editable(shape)
            if not isinstance(seq, MeshSequence):
                raise ShadeEditError(f"meshes[{shape!r}] must be a MeshSequence, got {show(seq)}")
            if not isinstance(editable, EditableMesh):
                raise ShadeEditError(f"shape {shape!r} is not a mesh: it cannot take a mesh"
                                     " sequence")
            self.meshes[editable.id] = seq
        self.frames = self.check_frames(frames)
        #: The frames the shot spans: its sequences' (all of them, whichever it renders: the
        #: turntable turns and the lattices are checked over these), or its own.
        self.span = (sorted(set.intersection(*(set(q.frames) for q in self.meshes.values())))
                     if self.meshes else list(self.frames))
        self.camera = CameraPath.still() if camera is None else camera
        if not isinstance(self.camera, CameraPath):
            raise ShadeEditError(f"camera must be a CameraPath, got {show(camera)}")
        self._rest = {}
        for shape, seq in self.meshes.items():
            self._rest[shape] = self._check_rest(session.shapes[shape], seq, rest)
        self._located: dict[str, OrderedDict] = {s: OrderedDict() for s in self.meshes}
        self._probe: dict[str, tuple] = {}
        self._lattices: dict[str, OrderedDict] = {s: OrderedDict() for s in self.meshes}
        sensor = session.sensor
        self._sensor_params = mi.traverse(sensor)
        self._base = np.array(sensor.world_transform().matrix, np.float64).reshape(4, 4)
        self._center = session.center() if session.default_shape is not None else None
        self.frame: int | None = None

    # ------------------------------------------------------------ checks
    def check_frames(self, frames) -> list[int]:
        """``frames`` checked: whole numbers inside every sequence (None: the shot's own)."""
        if frames is None:
            if not self.meshes:
                return [0]
            common = set.intersection(*(set(s.frames) for s in self.meshes.values()))
            return sorted(common)
        try:
            out = [f for f in frames]
        except TypeError:
            raise ShadeEditError(f"frames must be frame numbers (e.g. range(0, 20)), got"
                                 f" {show(frames)}") from None
        if not out:
            raise ShadeEditError("frames is empty: give at least one frame")
        for f in out:
            if isinstance(f, bool) or not isinstance(f, int | np.integer):
                raise ShadeEditError(f"frames must be whole numbers, got {show(f)}")
        for shape, seq in self.meshes.items():
            missing = sorted(set(out) - set(seq.frames))
            if missing:
                f = missing[0]
                more = (f" (and {len(missing) - 1} more frame{'s' * (len(missing) > 2)})"
                        if len(missing) > 1 else "")
                if seq.frames[0] < f < seq.frames[-1]:
                    raise ShadeEditError(
                        f"frame {f}{more} has no mesh file in the sequence of {shape!r}: its"
                        f" files hold frames {seq.frames[0]}..{seq.frames[-1]}, with gaps")
                raise ShadeEditError(
                    f"frame {f}{more} is outside the mesh sequence of {shape!r} (frames"
                    f" {seq.frames[0]}..{seq.frames[-1]})")
        return [int(f) for f in out]

    @staticmethod
    def _check_rest(editable: EditableMesh, seq: MeshSequence, rest) -> int:
        rest = seq.frames[0] if rest is None else rest
        if seq.vertex_count != len(editable.rest) or not np.array_equal(seq.faces,
                                                                         editable.faces):
            raise ShadeEditError(
                f"the mesh sequence of {editable.id!r} ({seq.vertex_count} vertices,"
                f" {len(seq.faces)} triangles) is not the scene's mesh ({len(editable.rest)}"
                f" vertices, {len(editable.faces)} triangles): every frame needs its topology")
        p = seq.positions(rest)
        size = float(np.ptp(editable.rest, axis=0).max()) or 1.0
        off = float(np.abs(p - editable.rest).max())
        if off > REST_TOLERANCE * size:
            raise ShadeEditError(
                f"{seq.name(rest)} (the rest pose) is not the scene's mesh {editable.id!r}:"
                f" vertices differ by up to {off:.3g} (the scene's mesh must be the pose the"
                " edits are made on; name it with rest=)")
        return rest

    # ------------------------------------------------------------ frames
    def _located_for(self, shape: str, drags) -> Located:
        editable = self.session.shapes[shape]
        key = (editable.edits.mode, *drags)
        cache = self._located[shape]
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
        mode = editable.edits.mode
        state = editable.field.state(list(drags), mode, exact=True)
        surface = editable.surface
        if not hasattr(surface, "faces"):  # a mesh edited as the sphere it samples
            from ..geometry.mesh import MeshSurface

            surface = MeshSurface(editable.rest, editable.faces, editable.rest_normals)
        lattice = self._pose_lattice(shape, tuple(drags), surface) if drags else state.lattice
        cache[key] = located = locate(surface, editable.rest, state.p, state.n, lattice)
        if len(cache) > LOCATED_CACHE:
            cache.popitem(last=False)
        return located

    def _pose_lattice(self, shape: str, drags: tuple, surface):
        """The stack's lattices checked in the shot's poses too (see refine_for_poses).

        Sequential stacks are made on their base's, as the field makes them: only the faces
        the newest edit reaches are refined again (a keyed edit that changes from frame to
        frame costs what it reaches, not the whole stack).
        """
        from ..edits.lattice import Lattice

        editable = self.session.shapes[shape]
        mode = editable.edits.mode
        cache = self._lattices[shape]
        key = (mode, *drags)
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
        state = editable.field.state(list(drags), mode, exact=True)
        moved = (np.any(state.p != editable.rest, axis=1)
                 | np.any(state.n != surface.normals, axis=1))
        changed = np.union1d(np.flatnonzero(moved[editable.faces].any(axis=1)),
                             state.lattice.faces)
        base = None
        if mode == "sequential" and len(drags) > 1:
            base = self._pose_lattice(shape, drags[:-1], surface)
            reached = editable.field.faces_reached(drags[-1])
            changed = np.intersect1d(changed, reached)
        poses, rigid = self._poses(shape)
        fresh = refine_for_poses(surface, editable.surface, drags, mode, state.p, state.n,
                                 editable.faces, changed, poses, rigid)
        lattice = fresh if base is None else Lattice.merge(base, fresh, drop=reached)
        cache[key] = lattice
        if len(cache) > 2 * LOCATED_CACHE:
            cache.popitem(last=False)
        return lattice

    def _poses(self, shape: str) -> list:
        """Poses the lattices are checked in: the :data:`PROBE_POSES` of the shot's span
        that differ most from the rest pose and from each other (farthest-point order, by
        the largest vertex distance), object space, with Mitsuba's vertex normals; and the
        faces they all move rigidly (:func:`~mi_shadeedit.edits.carry.rigid_faces`)."""
        if shape not in self._probe:
            from ..editable import seam_welded_normals
            from ..geometry.topology import angle_weighted_normals

            editable, seq = self.session.shapes[shape], self.meshes[shape]
            rng = np.random.default_rng(0)
            some = (np.arange(seq.vertex_count) if seq.vertex_count <= PROBE_VERTICES
                    else rng.choice(seq.vertex_count, PROBE_VERTICES, replace=False))
            sampled = np.stack([seq.positions(f)[some] for f in self.span])
            chosen = [sampled[0] * 0 + editable.rest[some]]  # the rest pose, checked anyway
            picks = []
            far = np.full(len(self.span), np.inf)
            for _ in range(min(PROBE_POSES, len(self.span))):
                far = np.minimum(far, np.abs(sampled - chosen[-1]).max(axis=(1, 2)))
                i = int(np.argmax(far))
                if far[i] <= 0:
                    break
                picks.append(i)
                chosen.append(sampled[i])
            poses = []
            for i in picks:
                p, n = seq.pose(self.span[i])
                if n is None:
                    n = angle_weighted_normals(p, editable.faces)
                    if editable.welds_seams:
                        n = seam_welded_normals(p, editable.faces, n)
                poses.append((p, _normalize(np.asarray(n, np.float64))))
            self._probe[shape] = (poses, rigid_faces(editable.rest, editable.faces, poses))
        return self._probe[shape]

    def inputs(self) -> list:
        """The files the shot reads: the scene's and the mesh sequences' (an output may not
        replace one of them)."""
        from pathlib import Path

        from ..fileio import scene_inputs

        out = list(scene_inputs(self.session.scene_path))
        for seq in self.meshes.values():
            out += [Path(seq.name(f)) for f in seq.frames if seq.name(f) != f"frame {f}"]
        return out

    # ------------------------------------------------------- prepared lookups
    def prepare(self, frame: int) -> None:
        """Locate the lookups ``frame`` shows (poses checked), without showing it."""
        for shape in self.meshes:
            keyed = bool(self.session.keys(shape))
            drags = (self.session.edits_at(frame, shape) if keyed
                     else list(self.session.shapes[shape].edits.drags))
            self._located_for(shape, drags)

    def prepared(self) -> dict:
        """What this shot has located and checked, to hand to another process's shot of the
        same spec (:meth:`adopt`): a worker then skips what the client did once."""
        return {"located": self._located, "lattices": self._lattices, "probe": self._probe}

    def adopt(self, prepared: dict) -> None:
        """Take another shot's :meth:`prepared` lookups (a shot of the same spec)."""
        for name in ("located", "lattices", "probe"):
            for shape, value in prepared[name].items():
                if shape in self.meshes:
                    getattr(self, f"_{name}")[shape] = value

    def show(self, frame: int) -> None:
        """Put the scene in the state of ``frame``: poses, edits and camera."""
        if isinstance(frame, bool) or not isinstance(frame, int | np.integer):
            raise ShadeEditError(f"frame must be a whole number, got {show(frame)}")
        frame = int(frame)
        if frame not in self.frames:
            raise ShadeEditError(f"frame {frame} is not in the shot (frames"
                                 f" {self.frames[0]}..{self.frames[-1]})")
        session, params = self.session, self.session.params
        session.frame = frame
        for shape, editable in session.shapes.items():
            keyed = bool(session.keys(shape))
            drags = session.edits_at(frame, shape) if keyed else list(editable.edits.drags)
            editable.shown = drags if keyed else None
            seq = self.meshes.get(shape)
            if seq is None:
                editable.apply(params)
                continue
            p_obj, n_obj = seq.pose(frame)
            world = _transform(editable.to_world, p_obj)
            if n_obj is None:
                normals = editable.pose_normals(params, world)
            else:
                normals = _normalize(n_obj @ editable._normal_to_world)
            editable.show_pose(params, world, normals, self._located_for(shape, drags),
                               write_positions=n_obj is not None)
        session._write_lattices()
        m = self.camera.to_world(frame, self.span, self._base, self._center)
        if m is not None:
            self._sensor_params["to_world"] = mi.ScalarTransform4f(m.astype(np.float32))
            self._sensor_params.update()
        params.update()
        self.frame = frame

    def render(self, frame: int, spp: int | None = None, seed: int = 0) -> np.ndarray:
        """Frame ``frame`` as an ``(H, W, 3)`` float32 image (seed ``seed + frame``),
        rendered in passes of bounded work: Ctrl-C takes effect within about a second."""
        seed = number(seed, "seed", lo=0, hi=2**32 - 1, integer=True)
        self.show(frame)
        return self.session.render(spp=spp, seed=frame_seed(seed, frame), passes=True)

    def close(self) -> None:
        """Back to the scene as the session had it: rest poses, the edits' own values, the
        scene's camera."""
        self._sensor_params["to_world"] = mi.ScalarTransform4f(self._base.astype(np.float32))
        self._sensor_params.update()
        self.session.show_frame(None)
        self.frame = None

    def __enter__(self) -> Shot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
