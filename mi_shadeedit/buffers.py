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

__all__ = ["ALIGN", "aligned", "dr_float", "dr_uint32"]

#: Bytes that Dr.Jit's widest CPU loads span (16 doubles): arrays aligned to it load alike.
ALIGN = 128


def aligned(values: np.ndarray) -> np.ndarray:
    """A copy of ``values`` (contiguous) whose data starts at a multiple of :data:`ALIGN`."""
    values = np.ascontiguousarray(values)
    buffer = np.empty(values.nbytes + ALIGN, np.uint8)
    start = (-buffer.ctypes.data) % ALIGN
    out = buffer[start:start + values.nbytes].view(values.dtype).reshape(values.shape)
    out[...] = values
    return out


def dr_float(values):
    """``mi.Float`` of ``values`` (flattened, float32), from a private aligned copy."""
    import mitsuba as mi

    return mi.Float(aligned(np.asarray(values, np.float32).ravel()))


def dr_uint32(values):
    """``mi.UInt32`` of ``values`` (flattened), from a private aligned copy."""
    import mitsuba as mi

    return mi.UInt32(aligned(np.asarray(values, np.uint32).ravel()))
