"""Rendering a shot to numbered frame files: atomic, resumable, one progress bar.

Every frame file is written atomically (a temporary file beside it, renamed when complete:
:func:`~mi_shadeedit.fileio.atomic_output`), so a frame file that exists is a finished
frame. A run therefore resumes by skipping the frames whose files exist; an interrupted or
killed run leaves finished frames and nothing half-written.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ShadeEditError
from ..fileio import IMAGE_EXTENSIONS, check_output, write_image
from ..values import one_line
from .sequence import frame_pattern

__all__ = ["SequenceResult", "frame_files", "pending", "progress_bar", "render_sequence"]


@dataclass
class SequenceResult:
    """What a sequence render did: frames rendered now and frames already there."""

    paths: dict[int, Path] = field(default_factory=dict)
    rendered: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    seconds: float = 0.0

    def __str__(self) -> str:
        n, k = len(self.rendered), len(self.skipped)
        return (f"{n} frame{'s' * (n != 1)} rendered, {k} already there,"
                f" in {self.seconds:.1f} s")


def frame_files(output, frames, inputs=(), made: list | None = None) -> dict[int, Path]:
    """The file of each frame for an output pattern (``out/frame_####.png``), checked.

    The pattern's folder is created if it does not exist (``made``, if given, gets the
    outermost folder created: :func:`remove_if_empty` takes it back when no frame came).

    Raises
    ------
    ShadeEditError
        A pattern without a frame number, an image kind that is not written, a folder that
        cannot be made or written, a frame file that is an input.
    """
    name, _, _ = frame_pattern(output, "output")
    paths = {int(f): Path(name(int(f))) for f in frames}
    folder = Path(os.path.abspath(next(iter(paths.values())))).parent if paths else None
    if folder is not None and not folder.exists():
        outermost = folder
        while not outermost.parent.exists() and outermost.parent != outermost:
            outermost = outermost.parent
        try:
            folder.mkdir(parents=True)
            if made is not None:
                made.append(outermost)
        except OSError as e:
            raise ShadeEditError(f"cannot make the output folder {one_line(str(folder))}:"
                                 f" {e.strerror or e}") from None
    for path in paths.values():
        check_output(path, inputs, IMAGE_EXTENSIONS)
    return paths


def remove_if_empty(made: list) -> None:
    """Take back folders :func:`frame_files` made, where they hold nothing (a run stopped
    before its first frame leaves no empty folder behind)."""
    for top in made:
        folders = sorted((p for p in [top, *top.rglob("*")] if p.is_dir()),
                         key=lambda p: len(p.parts), reverse=True)
        for folder in folders:
            with contextlib.suppress(OSError):  # not empty: kept
                folder.rmdir()


def pending(paths: dict[int, Path], resume: bool = True) -> list[int]:
    """The frames still to render: those whose file does not exist (all, without resume)."""
    return [f for f, p in paths.items() if not (resume and p.is_file())]


def progress_bar(total: int, done: int, progress: bool):
    """One tqdm bar for a shot's frames (``done`` of them already there)."""
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="frame", desc="shot", disable=not progress,
                dynamic_ncols=True)


def render_sequence(shot, output, spp: int | None = None, seed: int = 0, frames=None,
                    resume: bool = True, progress: bool = True, workers: int | None = None,
                    address: str | None = None) -> SequenceResult:
    """Render a shot's frames to numbered files (see the module notes).

    Parameters
    ----------
    shot
        A :class:`~.shot.Shot` (rendered here, in this process) or a
        :class:`~.spec.ShotSpec` (rendered here, or on a cluster with ``workers`` or
        ``address``).
    output
        The frame files, e.g. ``"out/frame_####.png"`` (PNG, JPEG or EXR).
    spp, seed
        Samples per pixel (None: the scene's) and the shot's seed (frame f renders with
        seed + f).
    frames
        Which of the shot's frames (default: all).
    resume
        Skip frames whose files exist (False: render every frame again).
    workers, address
        Render on a Dask cluster (:mod:`.farm`): a local one with ``workers`` processes, or
        the scheduler at ``address``.
    """
    from .shot import Shot
    from .spec import ShotSpec

    start = time.perf_counter()
    if isinstance(shot, ShotSpec):
        if workers is not None or address is not None:
            from .farm import render_on_cluster

            return render_on_cluster(shot, output, spp=spp, seed=seed, frames=frames,
                                     resume=resume, progress=progress, workers=workers,
                                     address=address)
        shot = shot.build()
    elif workers is not None or address is not None:
        raise ShadeEditError("rendering on a cluster needs a ShotSpec (files a worker can"
                             " load), not a Shot")
    if not isinstance(shot, Shot):
        raise ShadeEditError(f"shot must be a Shot or a ShotSpec, got {type(shot).__name__}")
    made: list[Path] = []
    try:
        frames = shot.frames if frames is None else shot.check_frames(frames)
        paths = frame_files(output, frames, shot.inputs(), made)
        todo = pending(paths, resume)
        result = SequenceResult(paths, skipped=[f for f in frames if f not in todo])
        with progress_bar(len(frames), len(result.skipped), progress) as bar:
            for f in todo:
                write_image(paths[f], shot.render(f, spp=spp, seed=seed))
                result.rendered.append(f)
                bar.update(1)
    finally:
        shot.close()
        remove_if_empty(made)
    result.seconds = time.perf_counter() - start
    return result
