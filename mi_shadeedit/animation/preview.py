"""A preview animation of a shot's rendered frames: ``.gif`` (imageio, Pillow) or ``.mp4``
(imageio with imageio-ffmpeg).

``imageio`` and ``imageio-ffmpeg`` are optional: ``pip install "mi_shadeedit[video]"``.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import MissingExtra, ShadeEditError
from ..values import number, one_line, show
from .sequence import frame_pattern

__all__ = ["PREVIEW_EXTENSIONS", "write_preview"]

#: Animations :func:`write_preview` writes, by suffix (any case).
PREVIEW_EXTENSIONS = (".gif", ".mp4")
#: Frame images :func:`write_preview` reads, by suffix (any case).
FRAME_EXTENSIONS = (".png", ".jpg", ".jpeg", ".exr")


def _frame_list(frame_files) -> list[Path]:
    """Frame image paths from a list, a ``{frame: path}`` mapping, a
    :class:`~.output.SequenceResult` or a pattern (every file it matches, by frame)."""
    if hasattr(frame_files, "paths") and isinstance(frame_files.paths, Mapping):
        frame_files = frame_files.paths
    if isinstance(frame_files, Mapping):
        return [Path(frame_files[k]) for k in sorted(frame_files)]
    if isinstance(frame_files, str | os.PathLike):
        _, pattern_glob, rx = frame_pattern(frame_files, "frame_files")
        found = sorted((int(m.group(1)), p) for p in glob.glob(pattern_glob)
                       if (m := rx.match(p)))
        if not found:
            raise ShadeEditError(f"no frame image matches {one_line(str(frame_files))}")
        return [Path(p) for _, p in found]
    try:
        items = list(frame_files)
    except TypeError:
        raise ShadeEditError(f"frame_files must be image paths, a {{frame: path}} mapping or"
                             f" a pattern, got {show(frame_files)}") from None
    for item in items:
        if not isinstance(item, str | os.PathLike):
            raise ShadeEditError(f"frame_files must hold paths, got {show(item)}")
    return [Path(item) for item in items]


def _read_frame(path: Path) -> np.ndarray:
    """An ``(H, W, 3)`` uint8 sRGB image: PNG/JPEG as stored, EXR tonemapped as
    :func:`~mi_shadeedit.fileio.write_image` writes a PNG (clamped, sRGB curve, 8 bits)."""
    shown = one_line(str(path))
    suffix = path.suffix.lower()
    if suffix not in FRAME_EXTENSIONS:
        raise ShadeEditError(f"frame image {shown}: not a PNG, JPEG or EXR file")
    if not path.is_file():
        raise ShadeEditError(f"frame image {shown} not found")
    if suffix == ".exr":
        import mitsuba as mi

        from ..values import mitsuba_message

        try:
            bitmap = mi.Bitmap(str(path)).convert(mi.Bitmap.PixelFormat.RGB,
                                                  mi.Struct.Type.UInt8, True)
        except (RuntimeError, ValueError, OSError) as e:
            raise ShadeEditError(f"cannot read frame image {shown}: {mitsuba_message(e)}"
                                 ) from None
        return np.array(bitmap, np.uint8).reshape(bitmap.height(), bitmap.width(), 3)
    import imageio.v3 as iio

    try:
        image = np.asarray(iio.imread(path))
    except Exception as e:  # imageio's plugins raise whatever their decoder does
        raise ShadeEditError(f"cannot read frame image {shown}:"
                             f" {one_line(str(e)) or type(e).__name__}") from None
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (1, 2, 3, 4):
        raise ShadeEditError(f"frame image {shown}: not a single image (shape {image.shape})")
    if image.shape[2] < 3:  # grey (and alpha)
        image = np.repeat(image[..., :1], 3, axis=2)
    image = image[..., :3]  # alpha dropped
    if image.dtype == np.uint16:
        image = np.round(image / 257.0)
    return np.clip(image, 0, 255).astype(np.uint8)


def _even(image: np.ndarray) -> np.ndarray:
    """Pad an odd side by repeating its last row or column (H.264's 4:2:0 needs even ones)."""
    h, w = image.shape[:2]
    return np.pad(image, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def check_writer(path: str | os.PathLike) -> None:
    """Raise the one-line error :func:`write_preview` would for a missing package (imageio;
    imageio-ffmpeg for .mp4): the command asks before any frame renders."""
    try:
        import imageio  # noqa: F401
    except ImportError:
        raise MissingExtra("writing a preview needs the imageio package: pip install"
                             " 'mi_shadeedit[video]' (in a clone: pip install '.[video]')"
                             ) from None
    if Path(path).suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()
        except (ImportError, RuntimeError):
            raise ShadeEditError("writing .mp4 needs the imageio-ffmpeg package (with its"
                                 " ffmpeg): pip install 'mi_shadeedit[video]' (in a clone:"
                                 " pip install '.[video]'), or write a .gif") from None


def write_preview(frame_files, path: str | os.PathLike, fps: float = 12) -> Path:
    """A preview animation of rendered frames: ``.gif`` or ``.mp4``.

    Parameters
    ----------
    frame_files
        The frame images in order: a list of paths, a ``{frame: path}`` mapping (in frame
        order; :func:`~.output.render_sequence`'s ``result.paths``, or the result itself), or
        a pattern such as ``"out/frame_####.png"`` (every file it matches). PNG and JPEG are
        shown as stored (alpha dropped, 16 bits rounded to 8); EXR is tonemapped as
        :func:`~mi_shadeedit.fileio.write_image` makes a PNG (clamped to [0, 1], sRGB curve,
        8 bits).
    path
        ``.gif`` (through imageio's Pillow plugin: 256 colours per frame, looping; Pillow
        merges identical consecutive frames into one longer one) or ``.mp4`` (H.264,
        yuv420p, through imageio-ffmpeg; an odd width or height gets its last column or row
        repeated). Written atomically.
    fps
        Frames per second (above 0, at most 240).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ShadeEditError
        One line: no frames, a frame that is missing, unreadable or of another size than the
        first, a path with another suffix or in a folder that does not exist, imageio or
        (for ``.mp4``) imageio-ffmpeg missing.
    """
    from ..fileio import atomic_output, check_output

    files = _frame_list(frame_files)
    if not files:
        raise ShadeEditError("frame_files is empty: give at least one frame image")
    out = check_output(path, inputs=files, kinds=PREVIEW_EXTENSIONS, what="path")
    fps = float(number(fps, "fps", lo=0, lo_open=True, hi=240))
    mp4 = out.suffix.lower() == ".mp4"
    check_writer(out)
    images = []
    for f in files:
        image = _read_frame(f)
        if images and image.shape != images[0].shape:
            raise ShadeEditError(
                f"frame image {one_line(f.name)} is {image.shape[1]}x{image.shape[0]}, the"
                f" first ({one_line(files[0].name)}) {images[0].shape[1]}x{images[0].shape[0]}:"
                " every frame needs the same size")
        images.append(image)
    try:
        with atomic_output(out, "path") as tmp:
            if mp4:
                import imageio.v2 as iio2

                with iio2.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                     pixelformat="yuv420p", macro_block_size=1,
                                     ffmpeg_log_level="error") as writer:
                    for image in images:
                        writer.append_data(_even(image))
            else:
                import imageio.v3 as iio

                iio.imwrite(tmp, np.stack(images), plugin="pillow", extension=".gif",
                            duration=1000.0 / fps, loop=0)
    except ShadeEditError:
        raise
    except Exception as e:  # imageio's plugins raise whatever their encoder does
        raise ShadeEditError(f"cannot write {one_line(str(out))}:"
                             f" {one_line(str(e))[:300] or type(e).__name__}") from None
    return out
