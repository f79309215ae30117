"""A shot described by files and numbers: what a worker process needs to build it again.

A :class:`ShotSpec` is plain data (picklable, printable): the scene file, its parameters,
the edit file, the mesh sequences' patterns, the frames and the camera path. Every process
that renders frames of the shot (the local one, or each worker of a cluster) builds the same
:class:`~.shot.Shot` from it once, and renders any frame the same, bit for bit.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from ..errors import ShadeEditError
from .camera import CameraPath
from .sequence import MeshSequence
from .shot import Shot

__all__ = ["ShotSpec"]


@dataclass(frozen=True)
class ShotSpec:
    """A shot as files and values (see the module notes).

    Attributes
    ----------
    scene
        The scene XML (a path, or a bundled scene's name).
    scene_params
        ``(name, value)`` pairs: the scene's ``<default>`` parameters (``-D``), ``width``
        and ``height``.
    variant
        Mitsuba variant (None: the active one, else ``llvm_ad_rgb``).
    edits
        An edit file (None: no edits).
    meshes
        ``(shape id or None, pattern)`` pairs: each moving mesh's files (None: the default
        shape). A relative pattern that names no file from the current folder is taken
        relative to the scene's folder (as Mitsuba takes a scene's file names).
    frames
        The shot's frames (None: the sequences').
    orbit
        A turntable's degrees over the shot (None: no turntable).
    camera
        A camera path file (None: the scene's camera, or the turntable).
    rest
        The frame whose pose is the scene's mesh (None: each sequence's first).
    """

    scene: str
    scene_params: tuple = ()
    variant: str | None = None
    edits: str | None = None
    meshes: tuple = ()
    frames: tuple | None = None
    orbit: float | None = None
    camera: str | None = None
    rest: int | None = None
    _absolute: bool = field(default=False, repr=False)

    def absolute(self) -> ShotSpec:
        """The same spec with every file path absolute (for processes in other folders)."""
        from ..session import _scene_file

        def a(p):
            return None if p is None else os.path.abspath(p) if os.path.exists(p) else p

        scene = _scene_file(self.scene)  # a bundled scene's name: its file
        meshes = tuple((s, os.path.abspath(_beside(p, scene))) for s, p in self.meshes)
        return ShotSpec(str(scene.resolve()), self.scene_params, self.variant, a(self.edits),
                        meshes, self.frames, self.orbit, a(self.camera), self.rest, True)

    def camera_path(self) -> CameraPath:
        if self.camera is not None and self.orbit is not None:
            raise ShadeEditError("give a turntable (--orbit) or a camera path (--camera), not"
                                 " both")
        if self.camera is not None:
            return CameraPath.load(self.camera)
        if self.orbit is not None:
            return CameraPath.turntable(self.orbit)
        return CameraPath.still()

    def build(self) -> Shot:
        """The shot: the scene loaded, its edits, its sequences read and checked."""
        from ..session import Session

        session = Session(self.scene, variant=self.variant, **dict(self.scene_params))
        if self.edits is not None:
            session.load_edits(self.edits)
        meshes = {}
        for shape, pattern in self.meshes:
            # Every frame on disk, whichever the shot renders: a subset of frames renders
            # as the whole shot does (its turntable and its lattices' poses).
            pattern = _beside(pattern, session.scene_path)
            meshes[session.editable(shape).id] = MeshSequence.from_pattern(pattern)
        frames = None if self.frames is None else list(self.frames)
        return Shot(session, meshes or None, frames, self.camera_path(), self.rest)


def _beside(pattern: str, scene_path) -> str:
    """``pattern`` as given, or relative to the scene's folder if only there it names files."""
    import glob

    from .sequence import frame_pattern

    _, here, _ = frame_pattern(pattern)
    if os.path.isabs(pattern) or glob.glob(here):
        return pattern
    beside = os.path.join(os.path.dirname(os.path.abspath(scene_path)), pattern)
    return beside if glob.glob(frame_pattern(beside)[1]) else pattern
