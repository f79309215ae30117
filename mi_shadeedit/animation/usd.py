r"""A shot's edited mesh as files other tools play: one USD file, mesh files per frame, a preview.

- :func:`bake_usd` writes one USD file (``.usd``/``.usdc`` binary, ``.usda`` text) holding the
  editable mesh as a ``UsdGeom.Mesh`` whose ``points``, ``normals`` and ``extent`` are time
  samples, one per frame (time code = frame number, 24 time codes per second). The normals are
  the *edited* per-vertex normals of each frame (the normal at each vertex's lookup point,
  carried to the pose: what :func:`~mi_shadeedit.bake.mesh_data` reads), so any USD renderer
  that interpolates vertex normals shades the edit that moves with the mesh.
- :func:`export_frames` writes one mesh file per frame (PLY, ``.glb``, ``.gltf``) through
  :func:`~mi_shadeedit.bake.export_mesh`: the same normals, with the faces whose lookup is
  sampled finer than their corners cut into sub-triangles (so a file's vertex count can change
  from frame to frame).
- A preview of the rendered frames: :func:`~.preview.write_preview`.

Examples
--------
>>> shot = Shot(session, MeshSequence.from_pattern("walk/body_####.ply"))
>>> bake_usd(shot, "body.usdc")                      # open in usdview, Blender, Houdini, ...
>>> export_frames(shot, "out/body_####.glb")

``usd-core`` is optional: ``pip install "mi_shadeedit[usd]"``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import MissingExtra, ShadeEditError
from ..values import one_line
from .sequence import frame_pattern

__all__ = ["USD_EXTENSIONS", "bake_usd", "export_frames"]

#: USD files :func:`bake_usd` writes, by suffix (any case): ``.usd`` and ``.usdc`` binary
#: (crate), ``.usda`` text.
USD_EXTENSIONS = (".usd", ".usda", ".usdc")
#: Time codes per second of the USD stage (and its frames per second).
TIME_CODES_PER_SECOND = 24.0


# ------------------------------------------------------------------- checks
def _frames(shot, frames) -> list[int]:
    """The shot's frames to write, in increasing order (default: all of them)."""
    if frames is None:
        return sorted(set(shot.frames))
    out = shot.check_frames(frames)
    outside = [f for f in out if f not in shot.frames]
    if outside:
        raise ShadeEditError(f"frame {outside[0]} is not in the shot (frames"
                             f" {shot.frames[0]}..{shot.frames[-1]})")
    return sorted(set(out))


def _mesh(shot, shape):
    from ..bake import _mesh as bake_mesh
    from .shot import Shot

    if not isinstance(shot, Shot):
        raise ShadeEditError(f"shot must be a Shot, got {type(shot).__name__}")
    return bake_mesh(shot.session, shape)



def _bar(total: int, progress: bool, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc=desc, disable=not progress, dynamic_ncols=True)


def _pose(shot, frame: int, shape: str):
    """The mesh's data at ``frame`` (object space): :func:`~mi_shadeedit.bake.mesh_data`."""
    from ..bake import mesh_data

    shot.show(frame)
    return mesh_data(shot.session, shape)


def _up_axis(shot) -> str:
    """``"Y"`` or ``"Z"``: the scene camera's up (its local +y in the world), rounded to
    the axis USD knows that it is closer to; Z where it is neither."""
    up = np.asarray(shot._base, np.float64)[:3, 1]
    return "Y" if abs(up[1]) > abs(up[2]) and abs(up[1]) > abs(up[0]) else "Z"


def _usd_modules():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt
    except ImportError:
        raise MissingExtra("writing USD needs the usd-core package: pip install"
                             " 'mi_shadeedit[usd]' (in a clone: pip install '.[usd]')"
                             ) from None
    return Gf, Sdf, Tf, Usd, UsdGeom, Vt


# ---------------------------------------------------------------------- USD
def bake_usd(shot, path: str | os.PathLike, shape: str | None = None,
             frames: Iterable[int] | None = None, progress: bool = True) -> Path:
    """Write one editable mesh of a shot, frame by frame, as one USD file.

    The stage holds ``/World`` (an ``Xform``, the default prim) and under it the mesh as a
    ``UsdGeom.Mesh`` named after the shape, with:

    - ``points``, ``normals`` and ``extent`` as time samples, one per frame, at time code =
      frame number (the stage's start and end time codes are the first and last frame, 24
      time codes and frames per second);
    - ``points``: the frame's pose in object space (the shape's file coordinates), float32;
    - ``normals``: the *edited* per-vertex normals of the frame (object space, unit;
      interpolation ``vertex``): :func:`~mi_shadeedit.bake.mesh_data`'s, the vertex normals
      :func:`~mi_shadeedit.bake.export_mesh` writes *without* its lattice refinement.
      Faces whose lookup the ``shadeedit`` BSDF samples finer than their corners show here
      as their corners' interpolation: time samples need the same topology in every frame,
      and the refinement differs from frame to frame;
    - ``faceVertexCounts``/``faceVertexIndices``: the mesh's triangles as Mitsuba holds them
      (vertices split at UV seams), ``orientation`` rightHanded, ``subdivisionScheme`` none
      (the normals are used as they are);
    - ``xformOp:transform``: the shape's ``to_world`` (constant), so the stage's world is
      the scene's. The stage's up axis is the scene camera's up (Y or Z, the one it is
      closer to; Z otherwise), ``metersPerUnit`` 1.

    Parameters
    ----------
    shot
        The :class:`~.shot.Shot` (its poses and keyed edits give each frame). It is left at
        rest (:meth:`~.shot.Shot.close`) afterwards.
    path
        The output file: ``.usd``, ``.usdc`` (binary) or ``.usda`` (text), any case; written
        atomically (a file that exists is complete).
    shape
        The editable mesh's id (default: the session's default shape).
    frames
        Which of the shot's frames (default: all), written in increasing order.
    progress
        Show a progress bar over the frames.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ShadeEditError
        One line: a shape that is not a mesh, a path with another suffix or in a folder that
        does not exist (or is an input of the shot), frames outside the shot, usd-core
        missing, or USD failing to write.
    """
    from ..fileio import atomic_output, check_output

    m = _mesh(shot, shape)
    out = check_output(path, inputs=shot.inputs(), kinds=USD_EXTENSIONS, what="path")
    todo = _frames(shot, frames)
    Gf, Sdf, Tf, Usd, UsdGeom, Vt = _usd_modules()
    faces = np.ascontiguousarray(m.faces, np.int32)
    name = Tf.MakeValidIdentifier(m.id)
    try:
        with atomic_output(out, "path") as tmp:
            stage = Usd.Stage.CreateNew(tmp)
            try:
                stage.SetStartTimeCode(todo[0])
                stage.SetEndTimeCode(todo[-1])
                stage.SetTimeCodesPerSecond(TIME_CODES_PER_SECOND)
                stage.SetFramesPerSecond(TIME_CODES_PER_SECOND)
                UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if _up_axis(shot) == "Y"
                                       else UsdGeom.Tokens.z)
                UsdGeom.SetStageMetersPerUnit(stage, 1.0)
                world = UsdGeom.Xform.Define(stage, "/World")
                stage.SetDefaultPrim(world.GetPrim())
                mesh = UsdGeom.Mesh.Define(stage, f"/World/{name}")
                # USD's matrices act on row vectors: the transpose of Mitsuba's.
                mesh.AddTransformOp().Set(Gf.Matrix4d(np.asarray(m.to_world, float).T.tolist()))
                mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
                    np.full(len(faces), 3, np.int32)))
                mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.ravel()))
                mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
                mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
                mesh.CreateDoubleSidedAttr(False)
                points, normals = mesh.CreatePointsAttr(), mesh.CreateNormalsAttr()
                mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
                extent = mesh.CreateExtentAttr()
                with _bar(len(todo), progress, "usd") as bar:
                    for f in todo:
                        data = _pose(shot, f, m.id)
                        p = np.ascontiguousarray(data.positions, np.float32)
                        n = np.ascontiguousarray(data.normals, np.float32)
                        points.Set(Vt.Vec3fArray.FromNumpy(p), float(f))
                        normals.Set(Vt.Vec3fArray.FromNumpy(n), float(f))
                        extent.Set(Vt.Vec3fArray.FromNumpy(np.stack([p.min(0), p.max(0)])),
                                   float(f))
                        bar.update(1)
                if not stage.GetRootLayer().Save():
                    raise ShadeEditError(f"cannot write {one_line(str(out))}: USD did not"
                                         " save the layer")
            finally:
                del stage  # the layer leaves USD's registry before the file is renamed
    except Tf.ErrorException as e:
        text = " ".join(str(e).split())
        raise ShadeEditError(f"cannot write {one_line(str(out))}: {text[:300]}") from None
    finally:
        shot.close()
    return out


# ------------------------------------------------------------ mesh files
def export_frames(shot, pattern: str | os.PathLike, shape: str | None = None,
                  frames: Iterable[int] | None = None, progress: bool = True) -> list[Path]:
    """Write one editable mesh of a shot as one mesh file per frame.

    Each file is :func:`~mi_shadeedit.bake.export_mesh` at that frame's pose: object-space
    positions and the edited per-vertex normals, with the faces whose lookup is sampled finer
    than their corners cut into sub-triangles (so the vertex count may change from frame to
    frame; :func:`bake_usd` keeps the topology instead).

    Parameters
    ----------
    shot
        The :class:`~.shot.Shot`; left at rest afterwards.
    pattern
        The files, naming the frame number (see :func:`~.sequence.frame_pattern`), e.g.
        ``"out/body_####.ply"`` or ``"out/body_{frame:04d}.glb"``: PLY, ``.glb`` or
        ``.gltf``. The folder is made if it does not exist; each file is written atomically.
    shape, frames, progress
        As :func:`bake_usd`.

    Returns
    -------
    list of Path
        The files, in frame order.

    Raises
    ------
    ShadeEditError
        One line: a shape that is not a mesh, a pattern without a frame number or with
        another suffix, a file that is an input of the shot, frames outside the shot.
    """
    from ..bake import MESH_EXTENSIONS, export_mesh
    from ..fileio import check_output

    m = _mesh(shot, shape)
    todo = _frames(shot, frames)
    name, _, _ = frame_pattern(pattern, "pattern")
    paths = [Path(name(f)) for f in todo]
    folder = Path(os.path.abspath(paths[0])).parent
    if not folder.exists():
        try:
            folder.mkdir(parents=True)
        except OSError as e:
            raise ShadeEditError(f"cannot make the folder {one_line(str(folder))}:"
                                 f" {e.strerror or e}") from None
    inputs = shot.inputs()
    for p in paths:
        check_output(p, inputs=inputs, kinds=MESH_EXTENSIONS, what="pattern")
    try:
        with _bar(len(todo), progress, "meshes") as bar:
            for f, p in zip(todo, paths, strict=True):
                shot.show(f)
                export_mesh(shot.session, m.id, p)
                bar.update(1)
    finally:
        shot.close()
    return paths
