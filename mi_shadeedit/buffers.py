"""numpy arrays handed to Dr.Jit: private copies, aligned alike.

Dr.Jit's CPU backend maps a numpy array's memory in place (no copy) and writes the pointer's
alignment into the kernels that read it (``align 4`` ... ``align 128``). So an array that numpy
happened to place differently makes another kernel (a compilation, ~60 ms), and numpy code that
later writes into the array it came from would change what Dr.Jit reads. Copies here start at
a multiple of :data:`ALIGN` and belong to Dr.Jit alone.

(A process abort the test suite once met, "invalid redefinition of function", was not
alignment: see the note in :class:`~mi_shadeedit.session.Session`'s constructor.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["ALIGN", "aligned", "aligned_empty", "dr_float", "dr_float_as_is", "dr_table",
           "dr_uint32", "host_view"]

#: Bytes that Dr.Jit's widest CPU loads span (16 doubles): arrays aligned to it load alike.
ALIGN = 128


def aligned(values: np.ndarray) -> np.ndarray:
    """A copy of ``values`` (contiguous) whose data starts at a multiple of :data:`ALIGN`."""
    values = np.asarray(values)
    out = aligned_empty(values.shape, values.dtype)
    out[...] = values
    return out


def aligned_empty(shape: tuple[int, ...], dtype) -> np.ndarray:
    """An uninitialised contiguous array whose data starts at a multiple of :data:`ALIGN`."""
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape)) * dtype.itemsize
    buffer = np.empty(nbytes + ALIGN, np.uint8)
    start = (-buffer.ctypes.data) % ALIGN
    return buffer[start:start + nbytes].view(dtype).reshape(shape)


def dr_table(rows: np.ndarray, last: np.ndarray):
    """``mi.Float`` of the rows of ``rows`` and then ``last`` (one row), flattened float32.

    Written straight into the aligned float32 copy Dr.Jit takes: a table of a million
    float64 rows is not converted, padded and copied again on the way (three temporaries).
    """
    import mitsuba as mi

    width = last.shape[-1]
    out = aligned_empty((len(rows) + 1, width), np.float32)
    out[:len(rows)] = np.reshape(rows, (-1, width))
    out[len(rows):] = last
    return mi.Float(out.reshape(-1))


def dr_float(values):
    """``mi.Float`` of ``values`` (flattened, float32), from a private aligned copy."""
    import mitsuba as mi

    return mi.Float(aligned(np.asarray(values, np.float32).ravel()))


def dr_float_as_is(values: np.ndarray):
    """``mi.Float`` of an :func:`aligned` float32 array, without another copy: the caller
    hands it over and never writes into it again (it may keep it, to read)."""
    import mitsuba as mi

    if values.dtype != np.float32 or not values.flags.c_contiguous \
            or values.ctypes.data % ALIGN:
        raise ValueError("dr_float_as_is takes an aligned contiguous float32 array")
    return mi.Float(values.reshape(-1))


def dr_uint32(values):
    """``mi.UInt32`` of ``values`` (flattened), from a private aligned copy."""
    import mitsuba as mi

    return mi.UInt32(aligned(np.asarray(values, np.uint32).ravel()))


def host_view(values, dtype, width: int) -> np.ndarray:
    """The values of an evaluated Dr.Jit array as a read-only ``(N, width)`` numpy array.

    On the CPU this is Dr.Jit's own memory (no copy: a mesh's positions, normals and faces
    are 48 bytes a vertex that Mitsuba holds anyway), kept alive by the view; from a GPU it
    is a copy. ``dtype`` may reinterpret an unsigned integer array as the signed one of the
    same width (faces: uint32 as int32), else it converts; a value that does not fit is a
    ValueError, never a wrapped index.
    """
    # A handle of our own on the same memory: what ``mi.traverse`` gives refers to the
    # shape's member, which a later ``params[key] = ...`` reassigns, freeing that memory
    # under a view of it. (A write through the shape's handle copies first: Dr.Jit copies a
    # variable that has other references before it scatters into it.)
    out = np.asarray(type(values)(values) if hasattr(values, "index") else values)
    dtype = np.dtype(dtype)
    if out.dtype != dtype:
        if dtype.kind == "i" and out.size and int(out.max()) > np.iinfo(dtype).max:
            raise ValueError(f"host_view: values up to {int(out.max())} do not fit {dtype}")
        same_width = (out.dtype.kind == "u" and dtype.kind == "i"
                      and out.dtype.itemsize == dtype.itemsize)
        out = out.view(dtype) if same_width else out.astype(dtype)
    out = out.reshape(-1, width)
    out.flags.writeable = False
    return out
