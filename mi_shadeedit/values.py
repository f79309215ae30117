"""The one place that turns user values into checked, typed values.

Everything a user or a script hands the package (JSON values from an edit file, strings from
the command line, arguments of the Python API) goes through these functions. Each returns a
plain Python value of the expected type, or raises :class:`~mi_shadeedit.errors.ShadeEditError`
whose message is one line naming the value and the problem, e.g.
``drag radius must be > 0, got -1``.

Numbers must be finite in single precision as well, since Mitsuba computes in float32: ``1e39``
is finite as a Python float but infinite once rendered.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .errors import ShadeEditError

#: Most samples per pixel a render takes (the command line's and the API's limit).
MAX_SPP = 2**20

#: The largest float32; numbers beyond it become infinite in a render.
FLOAT32_MAX = float(np.finfo(np.float32).max)
#: Largest edit file (or other JSON input) read, in bytes.
MAX_JSON_BYTES = 64 * 2**20
#: Deepest nesting of lists and objects accepted in a JSON input.
MAX_JSON_DEPTH = 64

__all__ = [
    "FLOAT32_MAX",
    "MAX_JSON_BYTES",
    "MAX_JSON_DEPTH",
    "choice",
    "file_path",
    "mitsuba_message",
    "number",
    "one_line",
    "parse_number",
    "point3",
    "read_json",
    "string",
]


# ------------------------------------------------------------------ formatting
def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped, so it is one line.

    Parameters
    ----------
    text
        Any message, possibly containing paths or values with newlines.

    Returns
    -------
    str
        The same text, with control characters written as ``\\n``, ``\\x1b`` and so on.
    """
    return re.sub(r"[\x00-\x1f\x7f]", lambda m: repr(m.group())[1:-1], str(text))


def show(value) -> str:
    """A short, one-line rendering of a user value for an error message."""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        value = int(value)
        if value.bit_length() <= 56:
            return str(value)
        if value.bit_length() > 13_000:  # str() refuses more than 4300 digits
            return f"an integer of about {int(value.bit_length() * math.log10(2))} digits"
        return f"a {len(str(abs(value)))}-digit integer"
    if isinstance(value, float | np.floating):
        return f"{float(value):.6g}"
    text = repr(value)
    return one_line(text if len(text) <= 60 else text[:57] + "...")


def mitsuba_message(e: BaseException) -> str:
    """Mitsuba's (or Dr.Jit's) exception text as one line.

    Source locations such as ``[xml.cpp:123]`` and embedded Python tracebacks are dropped;
    an embedded traceback is reduced to its last line.
    """
    text = re.sub(r"\[[\w.]+:\d+\]\s*", "", str(e)).strip()
    if "Traceback" in text:
        head, _, tail = text.partition("Traceback")
        lines = [ln for ln in tail.splitlines() if ln.strip()]
        last = re.sub(r"^\w*Error:\s*", "", lines[-1].strip()) if lines else ""
        text = head.rstrip(": ") + ": " + last
    text = " ".join(text.split())
    return one_line(text) or type(e).__name__


# --------------------------------------------------------------------- numbers
def _is_real(value) -> bool:
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "iuf"
    return isinstance(value, numbers.Real)


def _type_error(value, what: str, expected: str = "a number") -> ShadeEditError:
    if isinstance(value, bool | np.bool_):
        return ShadeEditError(f"{what} must be {expected}, not a boolean ({show(bool(value))})")
    if isinstance(value, str | bytes):
        return ShadeEditError(f"{what} must be {expected}, not a string: {show(value)}")
    if value is None:
        return ShadeEditError(f"{what} must be {expected}, got null/None")
    return ShadeEditError(f"{what} must be {expected}, got {type(value).__name__} {show(value)}")


def _bound_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None and not (lo_open or hi_open):
        return f"between {show(lo)} and {show(hi)}"
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {show(lo)}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {show(hi)}")
    return " and ".join(parts)


def _in_range(v, lo, hi, lo_open: bool, hi_open: bool) -> bool:
    if lo is not None and (v <= lo if lo_open else v < lo):
        return False
    return not (hi is not None and (v >= hi if hi_open else v > hi))


def number(
    value,
    what: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    integer: bool = False,
) -> float | int:
    """A checked real number.

    Parameters
    ----------
    value
        An ``int``, ``float`` or numpy scalar. Booleans and strings are rejected (JSON ``true``
        and ``"0.5"`` are not numbers).
    what
        Name of the value in messages, e.g. ``"drag radius"``.
    lo, hi
        Optional bounds; ``lo_open``/``hi_open`` make them strict.
    integer
        Require an integral value and return an ``int``.

    Returns
    -------
    float or int
        ``float(value)``, or ``int(value)`` with ``integer``.

    Raises
    ------
    ShadeEditError
        If the value is not a real number, not finite (also in float32), not integral when
        required, or out of range (e.g. ``drag radius must be > 0, got -1``).
    """
    if type(value) is float and not integer:  # the common case, checked without the ABCs
        if (math.isfinite(value) and abs(value) <= FLOAT32_MAX
                and _in_range(value, lo, hi, lo_open, hi_open)
                and (lo is None and hi is None
                     or _in_range(float(np.float32(value)), lo, hi, lo_open, hi_open))):
            return value
    if not _is_real(value):
        raise _type_error(value, what, "an integer" if integer else "a number")
    if isinstance(value, np.ndarray):
        value = value.item()
    exact = int(value) if isinstance(value, numbers.Integral) else None
    bounds = _bound_text(lo, hi, lo_open, hi_open)
    if exact is not None:
        # Compare exactly first: a 309-digit integer does not fit a float.
        if not _in_range(exact, lo, hi, lo_open, hi_open):
            raise ShadeEditError(f"{what} must be {bounds}, got {show(exact)}")
        if abs(exact) > FLOAT32_MAX:
            raise ShadeEditError(f"{what} is too large: {show(exact)} (at most {FLOAT32_MAX:.3g})")
        return exact if integer else float(exact)
    v = float(value)
    if not math.isfinite(v):
        raise ShadeEditError(f"{what} must be finite, got {show(v)}")
    if not _in_range(v, lo, hi, lo_open, hi_open):
        raise ShadeEditError(f"{what} must be {bounds}, got {show(v)}")
    if abs(v) > FLOAT32_MAX:
        raise ShadeEditError(
            f"{what} is too large: {show(v)} (infinite in single precision, at most"
            f" {FLOAT32_MAX:.3g})"
        )
    if integer:
        if not v.is_integer():
            raise ShadeEditError(f"{what} must be an integer, got {show(v)}")
        return int(v)
    with np.errstate(all="ignore"):
        v32 = float(np.float32(v))
    if not _in_range(v32, lo, hi, lo_open, hi_open):
        raise ShadeEditError(
            f"{what} must be {bounds}, got {show(v)} ({show(v32)} in single precision)"
        )
    return v


_INT_TEXT = re.compile(r"[+-]?\d+")


def parse_number(text: str, what: str, **ranges) -> float | int:
    """A number from a command-line string, checked by :func:`number`.

    Parameters
    ----------
    text
        The string, e.g. ``"16"``, ``"-0.5"``, ``"1e3"``. Surrounding spaces are ignored.
    what
        Name of the value in messages.
    **ranges
        ``lo``, ``hi``, ``lo_open``, ``hi_open``, ``integer`` as for :func:`number`.

    Raises
    ------
    ShadeEditError
        If ``text`` is not a number or the number is not acceptable.
    """
    if not isinstance(text, str):
        raise ShadeEditError(f"{what} must be given as text, got {type(text).__name__}")
    s = text.strip()
    if _INT_TEXT.fullmatch(s):
        if len(s.lstrip("+-")) > 4000:
            raise ShadeEditError(f"{what} is too large: {show(text)}")
        return number(int(s), what, **ranges)
    try:
        v = float(s)
    except ValueError:
        kind = "an integer" if ranges.get("integer") else "a number"
        raise ShadeEditError(f"{what} must be {kind}, got {show(text)}") from None
    if math.isinf(v) and not s.lstrip("+-").lower().startswith("inf"):
        raise ShadeEditError(f"{what} is too large: {show(text)} (overflows to infinity)")
    return number(v, what, **ranges)


def point3(value, what: str) -> tuple[float, float, float]:
    """Three finite real numbers (finite in float32 too), as a tuple of floats.

    Parameters
    ----------
    value
        A list, tuple or 1-D numpy array of length 3. A string such as ``"001"`` is rejected,
        not read character by character.
    what
        Name of the point in messages, e.g. ``"drag source"``.

    Raises
    ------
    ShadeEditError
        If ``value`` is not a sequence of exactly three acceptable numbers.
    """
    if isinstance(value, np.ndarray):
        if value.ndim != 1:
            raise ShadeEditError(f"{what} must be 3 numbers [x, y, z], got an array of shape"
                                 f" {value.shape}")
        items = list(value)
    elif isinstance(value, list | tuple):
        items = list(value)
    elif isinstance(value, str | bytes):
        raise ShadeEditError(f"{what} must be 3 numbers [x, y, z], not a string: {show(value)}")
    else:
        raise ShadeEditError(f"{what} must be 3 numbers [x, y, z], got {show(value)}")
    if len(items) != 3:
        raise ShadeEditError(f"{what} must be 3 numbers [x, y, z], got {len(items)}")
    x, y, z = (number(v, f"{what}[{i}]") for i, v in enumerate(items))
    return (x, y, z)


def file_path(value, what: str) -> Path:
    """A path given by a user: a non-empty ``str`` or ``os.PathLike`` without NUL characters.

    Parameters
    ----------
    value
        The value handed over, e.g. the ``path`` argument of ``save_edits``.
    what
        Name of the argument in messages, e.g. ``"path"``.

    Raises
    ------
    ShadeEditError
        If ``value`` is None, a number or anything else that is not a path, empty, or holds a
        NUL character (which no file name can).
    """
    if isinstance(value, bytes):
        value = os.fsdecode(value)
    if not isinstance(value, str | os.PathLike):
        kind = "None" if value is None else type(value).__name__
        raise ShadeEditError(f"{what} must be a str or os.PathLike, got {kind}"
                             f"{'' if value is None else ' ' + show(value)}")
    text = os.fspath(value)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text:
        raise ShadeEditError(f"{what} is empty; give a file path")
    if "\0" in text:
        raise ShadeEditError(f"{what} holds a NUL character: {show(text)}")
    return Path(text)


def string(value, what: str, expected: str = "a string") -> str:
    """A non-empty string, e.g. a shape id.

    Raises
    ------
    ShadeEditError
        If ``value`` is not a ``str`` or is empty (``shape must be a shape id (a string), got
        3``).
    """
    if not isinstance(value, str) or not value:
        raise ShadeEditError(f"{what} must be {expected}, got {show(value)}")
    return value


def choice(value, what: str, options: Iterable[str]) -> str:
    """One of ``options`` (exact, case-sensitive string match).

    Raises
    ------
    ShadeEditError
        If ``value`` is not a string or not one of the options.
    """
    options = tuple(options)
    listed = ", ".join(repr(o) for o in options)
    if not isinstance(value, str):
        raise ShadeEditError(f"{what} must be one of {listed}, got {show(value)}")
    if value not in options:
        raise ShadeEditError(f"{what} must be one of {listed}, got {show(value)}")
    return value


# ------------------------------------------------------------------------- JSON
class _JSONValueError(Exception):
    """Raised inside the JSON decoder's hooks; turned into a ShadeEditError with the path."""


def _bad_constant(name: str):
    raise _JSONValueError(f"{name} is not a number JSON allows (use a finite number)")


def _parse_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise _JSONValueError(f"number {text[:40]} is out of range (overflows to infinity)")
    return v


def _parse_int(text: str) -> int:
    if len(text) > 4000:
        raise _JSONValueError(f"an integer of {len(text)} digits is too long")
    return int(text)


def _no_duplicates(pairs: list[tuple[str, object]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise _JSONValueError(f"duplicate key {show(key)}")
        out[key] = value
    return out


_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*+(?:"|\Z)', re.S)
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


def json_depth(data: bytes) -> int:
    """The deepest nesting of ``[``/``{`` in JSON text, without recursion.

    Strings are skipped (an unterminated one runs to the end), so the scan is linear however
    the text is built; it does not check that the text is valid JSON.
    """
    if data.count(b"[") + data.count(b"{") <= MAX_JSON_DEPTH:
        return data.count(b"[") + data.count(b"{")
    brackets = _JSON_STRING.sub(b"", data).translate(None, _NOT_BRACKETS)
    depth, deepest = 0, 0
    chunk = 1 << 22
    for i in range(0, len(brackets), chunk):
        b = np.frombuffer(brackets[i:i + chunk], dtype=np.uint8)
        step = np.where((b == ord("[")) | (b == ord("{")), 1, -1).astype(np.int64)
        levels = depth + np.cumsum(step)
        deepest = max(deepest, int(levels.max()))
        depth = int(levels[-1])
    return deepest


def _read_bytes(path: Path, what: str) -> bytes:
    shown = one_line(str(path))
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ShadeEditError(f"{what} not found: {shown}") from None
    except (OSError, ValueError) as e:
        reason = getattr(e, "strerror", None) or one_line(str(e))
        raise ShadeEditError(f"cannot read {what} {shown}: {reason}") from None
    if path.is_dir():
        raise ShadeEditError(f"{what} {shown} is a folder, not a file")
    if not path.is_file():
        raise ShadeEditError(f"{what} {shown} is not a regular file")
    if st.st_size > MAX_JSON_BYTES:
        raise ShadeEditError(
            f"{what} {shown} is too large: {st.st_size} bytes (at most {MAX_JSON_BYTES // 2**20}"
            " MiB)"
        )
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_JSON_BYTES + 1)
    except OSError as e:
        reason = e.strerror or one_line(str(e))
        raise ShadeEditError(f"cannot read {what} {shown}: {reason}") from None
    if len(data) > MAX_JSON_BYTES:
        raise ShadeEditError(f"{what} {shown} is too large (at most {MAX_JSON_BYTES // 2**20} MiB)")
    return data


def read_json(path: str | os.PathLike, what: str = "edit file") -> object:
    """Read a JSON file strictly.

    Parameters
    ----------
    path
        The file.
    what
        What the file is, for messages (``"edit file"``).

    Returns
    -------
    object
        The decoded value: dicts, lists, strings, ints (exact, however long), floats, bools
        and None.

    Raises
    ------
    ShadeEditError
        One line naming the file for: a missing file, a folder, an unreadable or special file,
        more than 64 MiB, text that is not UTF-8, invalid JSON, nesting deeper than 64 levels,
        ``NaN``/``Infinity``, numbers that overflow a float (``1e999``) and duplicate keys.
    """
    path = file_path(path, f"{what} path")
    shown = one_line(str(path))
    data = _read_bytes(path, what)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ShadeEditError(
            f"{what} {shown} is not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})"
        ) from None
    depth = json_depth(data)
    if depth > MAX_JSON_DEPTH:
        raise ShadeEditError(
            f"{what} {shown} is nested too deeply ({depth} levels; at most {MAX_JSON_DEPTH})"
        )
    try:
        return json.loads(
            text,
            parse_float=_parse_float,
            parse_int=_parse_int,
            parse_constant=_bad_constant,
            object_pairs_hook=_no_duplicates,
        )
    except json.JSONDecodeError as e:
        raise ShadeEditError(f"{what} {shown} is not valid JSON: {one_line(str(e))}") from None
    except _JSONValueError as e:
        raise ShadeEditError(f"{what} {shown}: {e}") from None
    except RecursionError:  # cannot happen below MAX_JSON_DEPTH; kept as a last guard
        raise ShadeEditError(f"{what} {shown} is nested too deeply") from None
