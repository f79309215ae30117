"""numpy arrays handed to Dr.Jit (mi_shadeedit.buffers): private copies, aligned alike.

Dr.Jit's CPU backend maps numpy memory in place and writes the pointer's alignment into the
kernels: buffers placed differently made other kernels, and later numpy writes reached them.
"""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_shadeedit.buffers import ALIGN, aligned, dr_float, dr_uint32


def test_dr_jit_reads_numpy_in_place_so_a_plain_array_is_shared():
    """What the module guards against (if Dr.Jit ever copies, this says so)."""
    a = np.arange(8, dtype=np.float32)
    x = mi.Float(a)
    a[0] = 99
    assert float(x[0]) == 99


@pytest.mark.parametrize("offset", range(0, 8))
def test_copies_start_aligned_whatever_numpy_gave(offset):
    base = np.arange(64, dtype=np.float32)
    view = base[offset:offset + 40]  # starts at any multiple of 4 bytes
    out = aligned(view)
    assert out.ctypes.data % ALIGN == 0
    np.testing.assert_array_equal(out, view)


def test_dr_arrays_are_private_copies():
    a = np.linspace(0, 1, 37)
    faces = np.arange(12, dtype=np.int64).reshape(4, 3)
    x, i = dr_float(a), dr_uint32(faces)
    a[:] = -1
    faces[:] = 7
    np.testing.assert_array_equal(np.asarray(x), np.linspace(0, 1, 37, dtype=np.float32))
    np.testing.assert_array_equal(np.asarray(i), np.arange(12, dtype=np.uint32))
    assert dr.width(x) == 37 and dr.width(i) == 12
