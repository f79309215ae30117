"""numpy arrays handed to Dr.Jit (mi_shadeedit.buffers): private copies, aligned alike.

Dr.Jit's CPU backend maps numpy memory in place and writes the pointer's alignment into the
kernels: buffers placed differently made other kernels, and later numpy writes reached them.
"""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from conftest import ROOT

from mi_shadeedit.buffers import ALIGN, aligned, dr_float, dr_uint32, host_view

SPOT = ROOT / "scenes" / "meshes" / "spot.obj"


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


def test_host_views_are_mitsubas_memory_read_only_and_outlive_the_array():
    x = mi.UInt32(np.arange(12, dtype=np.uint32))
    dr.eval(x)
    ptr = np.asarray(x).ctypes.data
    v = host_view(x, np.int32, 3)
    assert v.dtype == np.int32 and v.shape == (4, 3)
    assert v.ctypes.data == ptr  # no copy on the CPU
    with pytest.raises(ValueError):
        v[0, 0] = 5  # never written: it is Mitsuba's memory
    del x
    others = [mi.UInt32(np.full(12, 7, np.uint32)) for _ in range(64)]
    dr.eval(others)
    np.testing.assert_array_equal(v.ravel(), np.arange(12))


def test_host_views_convert_what_they_cannot_reinterpret():
    big = mi.UInt32(np.array([0, 2**31 + 5, 1], np.uint32))  # does not fit int32
    with pytest.raises(ValueError, match="do not fit"):
        host_view(big, np.int32, 1)  # never a wrapped (negative) index
    wide = host_view(big, np.int64, 1)
    np.testing.assert_array_equal(wide.ravel(), [0, 2**31 + 5, 1])
    f = host_view(mi.Float([0.5, 1.5, 2.5]), np.float64, 3)
    assert f.dtype == np.float64 and not f.flags.writeable
    np.testing.assert_array_equal(f, [[0.5, 1.5, 2.5]])


def test_a_host_view_of_a_scene_parameter_outlives_its_reassignment():
    # mi.traverse's values refer to the shape's members: reassigning one freed the memory
    # under a view of it (a shot's rest frame came back with other positions).
    mesh = mi.load_dict({"type": "obj", "filename": str(SPOT)})
    params = mi.traverse(mesh)
    view = host_view(params["vertex_positions"], np.float32, 3)
    kept = view.copy()
    params["vertex_positions"] = dr.full(mi.Float, 5, 3 * len(kept))
    params.update()
    dr.flush_malloc_cache()
    others = [dr.full(mi.Float, 7, 3 * len(kept)) + i for i in range(64)]
    dr.eval(others)
    np.testing.assert_array_equal(view, kept)
