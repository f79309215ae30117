"""Sample lattices kept across edits: merging the newest edit's onto the stack's below.

``Lattice.merge(a, b, drop)`` gathers each face's samples straight from ``a`` or ``b`` (no
concatenated or subset copies: hundreds of MB after a broad edit on a 1e6-vertex mesh). It
must be exactly what the obvious reading says: every face of ``b``, with its samples, and
every face of ``a`` that is neither in ``drop`` nor looked at by ``b``'s refinement.
"""

from __future__ import annotations

import numpy as np
import pytest

from mi_shadeedit.edits.lattice import Lattice, lattice_bary, locate, sample_at


def _lattice(rng, faces, checked=()) -> Lattice:
    """Lattices of random resolutions (2-5) on ``faces`` with random samples."""
    faces = np.sort(np.asarray(faces, np.int64))
    res = rng.integers(2, 6, len(faces)).astype(np.int64)
    sizes = (res + 1) * (res + 2) // 2
    offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    total = int(sizes.sum())
    return Lattice(faces, res, offset, rng.normal(size=(total, 3)), rng.normal(size=(total, 3)),
                   np.union1d(faces, np.asarray(checked, np.int64)))


def _per_face(lat: Lattice) -> dict:
    """face -> (R, its positions, its normals)."""
    out = {}
    for f, r, o in zip(lat.faces, lat.res, lat.offset, strict=True):
        size = (r + 1) * (r + 2) // 2
        out[int(f)] = (int(r), lat.p[o:o + size], lat.n[o:o + size])
    return out


@pytest.mark.parametrize("seed", range(4))
def test_merge_keeps_bs_faces_and_as_others(seed):
    rng = np.random.default_rng(seed)
    a = _lattice(rng, rng.choice(60, 25, replace=False))
    b = _lattice(rng, rng.choice(60, 12, replace=False), checked=rng.choice(60, 8))
    drop = rng.choice(60, 10, replace=False)

    merged = Lattice.merge(a, b, drop=drop)

    pa, pb = _per_face(a), _per_face(b)
    expect = {f: v for f, v in pa.items() if f not in set(drop) and f not in set(b.checked)}
    expect.update(pb)
    got = _per_face(merged)
    assert list(merged.faces) == sorted(expect)  # sorted, each face once
    for f, (r, p, n) in expect.items():
        assert got[f][0] == r
        np.testing.assert_array_equal(got[f][1], p)
        np.testing.assert_array_equal(got[f][2], n)
    np.testing.assert_array_equal(merged.checked, b.checked)
    assert merged.samples == sum(len(p) for _, p, _ in expect.values())  # nothing left over


def test_merge_with_drop_is_merge_of_without():
    rng = np.random.default_rng(7)
    a = _lattice(rng, rng.choice(200, 90, replace=False))
    b = _lattice(rng, rng.choice(200, 40, replace=False), checked=rng.choice(200, 30))
    drop = rng.choice(200, 50, replace=False)
    one, two = Lattice.merge(a, b, drop=drop), Lattice.merge(a.without(drop), b)
    for name in ("faces", "res", "offset", "p", "n", "checked"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)


def test_merge_onto_nothing_and_of_nothing():
    rng = np.random.default_rng(3)
    b = _lattice(rng, [3, 9, 4])
    for merged in (Lattice.merge(Lattice.empty(), b), Lattice.merge(Lattice.empty(), b,
                                                                   drop=[4])):
        np.testing.assert_array_equal(merged.faces, [3, 4, 9])
        np.testing.assert_array_equal(merged.p, np.concatenate(
            [_per_face(b)[f][1] for f in (3, 4, 9)]))
    a = _lattice(rng, [1, 2])
    kept = Lattice.merge(a, Lattice.empty(), drop=[2])
    np.testing.assert_array_equal(kept.faces, [1])
    np.testing.assert_array_equal(kept.p, _per_face(a)[1][1])


@pytest.mark.parametrize("res", [2, 3, 5])
def test_a_point_a_rounding_past_a_faces_far_edge_reads_only_that_faces_samples(res):
    """Barycentrics of a point carried onto a face can miss its far edge (b1 + b2 = 1) by a
    rounding. The last row of sub-triangles has no upper one: such a point must blend that
    face's own samples, as on the edge, not read past them (the next face's samples, or
    past the end of the array for the last face: an IndexError in a three-edit solve)."""
    # Samples that are a plane's: positions on the face (linear in the barycentrics), so
    # the exact answer at any point of the face is known.
    corners = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0]])
    b = lattice_bary(res)
    p = b @ corners
    n = np.tile([0.0, 0, 1], (len(p), 1))
    size = len(p)
    lat = Lattice(np.array([3, 7]), np.array([res, res]), np.array([0, size]),
                  np.concatenate([p + 5.0, p]), np.concatenate([n, n]), np.array([3, 7]))
    t = np.linspace(0.05, 0.95, 7)
    on_edge = np.stack([np.zeros_like(t), 1 - t, t], axis=1)
    past = on_edge + np.array([-2e-12, 1e-12, 1e-12])
    corners_idx, _ = locate(res, past)
    assert corners_idx.max() < size
    for face in (3, 7):  # the first lattice, and the last one in the array
        got_p, got_n = sample_at(lat, np.full(len(t), face), past, np.ones(len(t)))
        want = on_edge @ corners + (5.0 if face == 3 else 0.0)
        np.testing.assert_allclose(got_p, want, atol=1e-9)
        np.testing.assert_allclose(got_n, np.tile([0.0, 0, 1], (len(t), 1)), atol=1e-12)


def test_lattices_checked_a_chunk_of_faces_at_a_time_are_those_checked_at_once(monkeypatch):
    """The interpolation error is taken a chunk of faces at a time (its temporaries were
    225 MB at a 1e6-vertex mesh's peak): the lattices are the same, bit for bit, with chunks
    of a few faces and with all of a block's faces at once."""
    import mi_shadeedit as se
    from mi_shadeedit.edits import lattice as lattice_module
    from mi_shadeedit.edits.field import LookupField
    from mi_shadeedit.geometry.generate import lumpy_sphere
    from mi_shadeedit.geometry.mesh import MeshSurface

    p, f, n = lumpy_sphere(3)
    surface = MeshSurface(p, f, n)
    a = surface.project_np(p[:1])[0]
    b = surface.project_np((a + np.array([0.12, -0.05, 0.04]))[None])[0]
    drag = se.Drag(a, b, radius=0.5)
    made = []
    for chunk in (1 << 40, 40):  # at once; a few faces a chunk (at R = 4, 46 test points)
        monkeypatch.setattr(lattice_module, "CHUNK", chunk)
        field = LookupField(surface, surface.vertex_points(), surface.normals, f)
        made.append(field.state([drag]).lattice)
    once, chunked = made
    assert (once.res >= 4).any(), "the case must refine past R = 2"
    for name in ("faces", "res", "offset", "p", "n", "checked"):
        assert np.array_equal(getattr(once, name), getattr(chunked, name)), name


def test_the_material_tables_samples_are_the_world_lattice_rounded_once_to_float32(monkeypatch):
    """The samples go to the material in float32, a block at a time: each is the world-space
    sample computed whole in float64 (normal then position, the normal unit), rounded once,
    as the table always held them."""
    from mi_shadeedit import lattices

    rng = np.random.default_rng(4)
    lat = _lattice(rng, rng.choice(50, 20, replace=False))
    world = rng.normal(size=(60, 3)).astype(np.float32)
    faces = rng.integers(0, 60, (50, 3))
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rng.normal(size=(3, 3)), rng.normal(size=3)
    n_to_world = np.linalg.inv(m[:3, :3])
    monkeypatch.setattr(lattices, "BLOCK", 7)  # many blocks, the last a partial one
    _, samples = lattices.records(lat, world, faces, m, n_to_world, 0)
    n = lat.n @ n_to_world
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    whole = np.concatenate([n, lat.p @ m[:3, :3].T + m[:3, 3]], 1)
    assert samples.dtype == np.float32 and len(samples) % 7
    np.testing.assert_array_equal(samples, whole.astype(np.float32))
