"""The one place that owns output paths: checking them, and writing so nothing is ever lost.

- :func:`check_output` vets an output path *before* any work is done: its suffix, its folder,
  that it is not an input (the scene, the edit file, files the scene references).
- :func:`atomic_output` writes through a temporary file beside the target and renames it on
  success; on any exception, Ctrl-C or SIGTERM the temporary file is removed and an existing
  target is left as it was.
- :func:`check_resolution` bounds image sizes before anything is rendered.

Temporary files are named ``.shadeedit-<host>-<pid>-<random><suffix>``: a writer killed
outright (``kill -9``, a power cut) cannot remove its own, so every later write into the same
folder removes those whose writer is gone (:func:`remove_stale_temp_files`).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import re
import signal
import socket
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator
from pathlib import Path

from .errors import ShadeEditError
from .values import file_path, mitsuba_message, number, one_line

#: Image formats the writers produce, chosen by suffix (any case).
IMAGE_EXTENSIONS = (".png", ".exr", ".jpg", ".jpeg")
#: Largest image side, in pixels.
MAX_SIDE = 16384
#: Largest image, in pixels (2**26: 64 Mpixel).
MAX_PIXELS = 2**26
#: Prefix of the temporary files :func:`atomic_output` creates.
TEMP_PREFIX = ".shadeedit-"
#: A temporary file of this tool older than this (seconds) is stale whoever wrote it: a write
#: takes seconds, and a pid may have been reused by then.
STALE_SECONDS = 6 * 3600
#: Suffixes of the temporary files of versions that did not name the writer (no host, no pid).
_OLD_TEMP_SUFFIXES = (*IMAGE_EXTENSIONS, ".json", ".xml", ".probe")
_TEMP_NAME = re.compile(
    re.escape(TEMP_PREFIX) + r"(?:(?P<host>[0-9a-f]{8})-(?P<pid>\d{1,10})-)?"
    r"[a-z0-9_]{8}(?P<suffix>\.\w+)?")


class Terminated(BaseException):
    """Raised in the main thread by SIGTERM while :func:`atomic_output` is writing."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(f"terminated by signal {signum}")
        self.signum = signum


def check_resolution(width, height) -> tuple[int, int]:
    """A checked image size.

    Parameters
    ----------
    width, height
        Pixels; integers from 1 to :data:`MAX_SIDE`, with ``width * height`` at most
        :data:`MAX_PIXELS`.

    Returns
    -------
    tuple of int
        ``(width, height)``.

    Raises
    ------
    ShadeEditError
        If either side or the pixel count is out of range.
    """
    w = number(width, "image width", lo=1, hi=MAX_SIDE, integer=True)
    h = number(height, "image height", lo=1, hi=MAX_SIDE, integer=True)
    if w * h > MAX_PIXELS:
        raise ShadeEditError(
            f"image {w}x{h} has {w * h} pixels, more than the {MAX_PIXELS} (2**26) allowed"
        )
    return w, h


# ------------------------------------------------------------ temporary files
@functools.cache
def _host_tag() -> str:
    """8 hex digits naming this machine: a pid means something only on the host it ran on."""
    return hashlib.sha1(socket.gethostname().encode(errors="replace")).hexdigest()[:8]


def temp_prefix() -> str:
    """The name prefix of this process's temporary files: ``.shadeedit-<host>-<pid>-``."""
    return f"{TEMP_PREFIX}{_host_tag()}-{os.getpid()}-"


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # another user's process (or not a pid we can ask about): keep its file
    return True


def _is_stale(m: re.Match, age: float) -> bool:
    if age > STALE_SECONDS:
        return True
    if m["pid"] is None:  # an older version's name: only its age tells
        return False
    return m["host"] == _host_tag() and not _alive(int(m["pid"]))


def remove_stale_temp_files(folder: str | os.PathLike) -> list[str]:
    """Remove the temporary files of this tool in ``folder`` that no writer will finish.

    A file named by :func:`temp_prefix` is stale when its process (on this host) is gone; any
    of them, and those of older versions that carry no pid (``.shadeedit-XXXXXXXX.png``),
    once it is older than :data:`STALE_SECONDS`. Only regular files are removed. Never raises:
    what cannot be listed or removed is left.

    Returns
    -------
    list of str
        The names removed.
    """
    removed = []
    now = time.time()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(TEMP_PREFIX):
            continue
        m = _TEMP_NAME.fullmatch(entry.name)
        if m is None or (m["pid"] is None and (m["suffix"] or "") not in _OLD_TEMP_SUFFIXES):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
            if not entry.is_file(follow_symlinks=False):
                continue
            if _is_stale(m, now - st.st_mtime):
                os.remove(entry.path)
                removed.append(entry.name)
        except OSError:
            continue
    return removed


# ---------------------------------------------------------------- output paths
def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def _check_folder(folder: Path, shown: str, what: str = "output") -> None:
    if not folder.exists():
        raise ShadeEditError(f"{what} folder does not exist: {one_line(str(folder))}")
    if not folder.is_dir():
        raise ShadeEditError(f"cannot write {what} {shown}: {one_line(str(folder))} is a file,"
                             " not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ShadeEditError(f"cannot write {what} {shown}: folder {one_line(str(folder))} is"
                             " not writable")
    try:  # os.access does not know read-only file systems, and root passes it everywhere
        fd, probe = tempfile.mkstemp(dir=folder, prefix=temp_prefix(), suffix=".probe")
    except OSError as e:
        raise ShadeEditError(f"cannot write {what} {shown}: cannot create files in"
                             f" {one_line(str(folder))} ({e.strerror or e})") from None
    os.close(fd)
    os.remove(probe)


def check_output(
    path: str | os.PathLike,
    inputs: Iterable[str | os.PathLike] = (),
    kinds: Iterable[str] | None = IMAGE_EXTENSIONS,
    what: str = "output",
    example: str = "render",
) -> Path:
    """Check that ``path`` can be written, without touching anything.

    Parameters
    ----------
    path
        The output file. A symbolic link is followed (its target is what gets replaced).
    inputs
        Files read by the same command; the output may not be any of them (also through a
        hard or symbolic link).
    kinds
        Accepted suffixes, compared case-insensitively (``out.PNG`` is a PNG); None: any.
    what
        The path's name in messages: ``"output"`` (the command's ``-o``), or the name of the
        argument that gave it (``"path"``).
    example
        The file name a folder given as the path is told to take (``render`` + the first
        kind: ``render.png``).

    Returns
    -------
    Path
        The path to write.

    Raises
    ------
    ShadeEditError
        If the path is not a path (None, a number), the suffix is not accepted, the path is
        a folder or a special file, its folder does not exist or cannot be written, the file
        is read-only, or it is an input.
    """
    out = file_path(path, what)
    shown = one_line(str(out))
    kinds = None if kinds is None else tuple(k.lower() for k in kinds)
    for inp in inputs:
        if inp is not None and _same_file(out, Path(inp)):
            raise ShadeEditError(f"{what} {shown} is an input file of this command; choose"
                                 " another output path")
    target = Path(os.path.realpath(out)) if out.is_symlink() else out
    if target.is_dir():
        named = f"such as {one_line(str(out / (example + kinds[0])))}" if kinds else "in it"
        raise ShadeEditError(f"{what} {shown} is a folder; give a file name {named}")
    if kinds is not None and out.suffix.lower() not in kinds:
        raise ShadeEditError(f"{what} must end in {', '.join(kinds)} (any case): {shown}")
    if target.exists() and not target.is_file():
        raise ShadeEditError(f"{what} {shown} exists and is not a regular file")
    if target.exists() and not target.stat().st_mode & 0o222:
        raise ShadeEditError(f"{what} {shown} is read-only; nothing was written")
    _check_folder(Path(os.path.abspath(target)).parent, shown, what)
    return out


def scene_inputs(scene_path: str | os.PathLike) -> list[Path]:
    """The scene file and the files it names (``filename`` properties and includes).

    Values holding ``$parameters`` are skipped; a scene that is not valid XML gives just the
    scene itself (loading it reports the problem).
    """
    scene = Path(scene_path)
    found = [scene]
    try:
        root = ET.parse(scene).getroot()
    except (ET.ParseError, OSError, ValueError):
        return found
    for el in root.iter():
        names = []
        if el.get("name") == "filename" and el.get("value"):
            names.append(el.get("value"))
        if el.tag == "include" and el.get("filename"):
            names.append(el.get("filename"))
        found += [scene.parent / n for n in names if "$" not in n]
    return found


# --------------------------------------------------------------------- writing
def _default_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """While inside, SIGTERM raises :class:`Terminated` (main thread only), so that
    ``finally`` blocks run; the previous handler is restored on the way out."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated(signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _mkstemp_blocking_signals(folder: str, suffix: str) -> str:
    """Create the temporary file with SIGINT/SIGTERM held, so no signal lands in between."""
    held = {signal.SIGINT, signal.SIGTERM}
    in_main = threading.current_thread() is threading.main_thread()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held) if in_main else None
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=temp_prefix(), suffix=suffix)
        os.close(fd)
        return tmp
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, what: str = "output") -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    The temporary file's suffix is the target's in lower case (writers such as Mitsuba's pick
    the format from it and know only lower case), and the result gets the permissions a plain
    ``open(path, "w")`` would give. A symbolic link at ``path`` is written through. On any
    exception, Ctrl-C or SIGTERM (which raises :class:`Terminated` meanwhile) the temporary
    file is removed and ``path`` is left as it was. Stale temporary files of killed writers in
    the same folder are removed first (:func:`remove_stale_temp_files`).

    Raises
    ------
    ShadeEditError
        Naming ``what`` (the argument that gave the path), if ``path`` is not a path, is a
        folder, or its folder does not exist or takes no new file.
    """
    path = os.fspath(file_path(path, what))
    if os.path.islink(path):
        path = os.path.realpath(path)
    if os.path.isdir(path):
        raise ShadeEditError(f"{what} {one_line(path)} is a folder; give a file name in it")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ShadeEditError(f"{what} folder does not exist: {one_line(folder)}")
    remove_stale_temp_files(folder)
    suffix = os.path.splitext(path)[1].lower()
    with sigterm_raises():
        tmp = None
        try:
            try:
                tmp = _mkstemp_blocking_signals(folder, suffix)
            except OSError as e:
                raise ShadeEditError(
                    f"cannot write {what} {one_line(path)}: {e.strerror or e}"
                ) from None
            yield tmp
            os.chmod(tmp, _default_mode())
            os.replace(tmp, path)
        finally:
            if tmp is not None and os.path.exists(tmp):
                os.remove(tmp)


def _float_image(image):
    """``image`` as a float32 (H, W, 3) or (H, W, 4) array of finite values, or a one-line
    refusal (Mitsuba's writer turns integers into black and names channels, not arrays)."""
    import numpy as np

    try:
        array = np.asarray(image)
    except (TypeError, ValueError):
        array = np.asarray(None)
    if array.dtype.kind not in "fiu" or array.dtype == bool:
        raise ShadeEditError(f"the image must be an array of numbers, got"
                             f" {type(image).__name__} of {array.dtype}; nothing was written")
    if array.ndim != 3 or array.shape[2] not in (3, 4) or 0 in array.shape:
        raise ShadeEditError(f"the image must be (H, W, 3) or (H, W, 4) (linear RGB[A]), got"
                             f" shape {array.shape}; nothing was written")
    if array.dtype.kind != "f":
        raise ShadeEditError(f"the image must hold linear floats (as a render does), got"
                             f" {array.dtype}; nothing was written")
    if not np.isfinite(array).all():
        raise ShadeEditError("the image holds NaN or Inf values; nothing was written")
    return array.astype(np.float32, copy=False)


def write_image(path: str | os.PathLike, image) -> None:
    """Write an (H, W, 3) or (H, W, 4) float image (EXR linear; PNG/JPEG sRGB 8-bit) atomically.

    The suffix may be in any case (``out.PNG``): the temporary file is given a lower-case one,
    which is all Mitsuba's writer understands.
    """
    import mitsuba as mi

    suffix = Path(path).suffix.lower()
    if suffix not in IMAGE_EXTENSIONS:
        raise ShadeEditError(f"cannot write {one_line(str(path))}: an image is"
                             f" {', '.join(IMAGE_EXTENSIONS)}; nothing was written")
    image = _float_image(image)
    check_resolution(image.shape[1], image.shape[0])
    with atomic_output(path) as tmp:
        try:
            mi.util.write_bitmap(tmp, image, write_async=False)
        except (RuntimeError, ValueError, OSError) as e:
            raise ShadeEditError(f"cannot write {one_line(str(path))}: "
                                 f"{mitsuba_message(e)}") from None
