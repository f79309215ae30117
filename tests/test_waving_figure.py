"""The generated waving figure: one watertight mesh, the same faces in every frame."""

import math

import mitsuba as mi  # conftest has imported mi_shadeedit first
import numpy as np
import pytest

import mi_shadeedit as se
from mi_shadeedit.geometry.generate import (
    _FIGURE_CENTRE,
    _FIGURE_SHOULDER,
    _waving_figure_rig,
    icosphere_vertex_count,
    waving_figure,
    write_sequence,
)
from mi_shadeedit.geometry.mesh import area_weighted_normals


@pytest.fixture(scope="module")
def figure():
    return waving_figure()


def _signed_volume(p, faces):
    a, b, c = (p[faces[:, k]] for k in range(3))
    return np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0


def _areas(p, faces):
    a, b, c = (p[faces[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def _edges(faces):
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def _edge_triangle_crossings(p, faces):
    """How many (edge, triangle) pairs sharing no vertex cross: 0 for a mesh that doesn't
    self-intersect (two triangles that intersect have an edge of one crossing the other)."""
    edges = np.unique(np.sort(_edges(faces), axis=1), axis=0)
    a, b, c = (p[faces[:, k]] for k in range(3))
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    p0, p1 = p[edges[:, 0]], p[edges[:, 1]]
    elo, ehi = np.minimum(p0, p1), np.maximum(p0, p1)
    count = 0
    step = max(1, 200_000 // len(faces))
    for start in range(0, len(edges), step):
        rows = np.arange(start, min(start + step, len(edges)))
        near = np.all((elo[rows, None] <= hi[None]) & (ehi[rows, None] >= lo[None]), axis=2)
        ie, it = np.nonzero(near)
        ie = rows[ie]
        shared = (edges[ie, :1] == faces[it]).any(1) | (edges[ie, 1:] == faces[it]).any(1)
        ie, it = ie[~shared], it[~shared]
        # Moeller-Trumbore with the segment p0 -> p1.
        o, d = p0[ie], p1[ie] - p0[ie]
        e1, e2 = b[it] - a[it], c[it] - a[it]
        pv = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, pv)
        ok = np.abs(det) > 1e-15
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = o - a[it]
        u = np.einsum("ij,ij->i", tv, pv) * inv
        qv = np.cross(tv, e1)
        v = np.einsum("ij,ij->i", d, qv) * inv
        t = np.einsum("ij,ij->i", e2, qv) * inv
        count += int((ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)).sum())
    return count


def test_shapes_counts_and_rest_frame(figure):
    positions, faces, normals = figure
    assert positions.shape == (20, 642, 3) and positions.dtype == np.float64
    assert faces.shape == (1280, 3) and faces.dtype == np.int64
    assert normals.shape == (642, 3) and normals.dtype == np.float64
    assert faces.min() == 0 and faces.max() == 641
    assert np.isfinite(positions).all()
    # Frame 0 is the rest pose, whatever the frame count; the faces don't depend on it.
    rest, rest_faces, _ = _waving_figure_rig(3)
    np.testing.assert_array_equal(positions[0], rest)
    np.testing.assert_array_equal(faces, rest_faces)
    one, one_faces, one_normals = waving_figure(frames=1)
    assert one.shape == (1, 642, 3)
    np.testing.assert_array_equal(one[0], rest)
    np.testing.assert_array_equal(one_faces, faces)
    np.testing.assert_array_equal(one_normals, normals)
    np.testing.assert_array_equal(normals, area_weighted_normals(rest, faces))
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    # Outward: the surface is star-shaped from the figure's centre, so they face away from it.
    assert (np.einsum("ij,ij->i", normals, rest - _FIGURE_CENTRE) > 0).all()
    p, q = waving_figure(subdivisions=4)[0], icosphere_vertex_count(4)
    assert p.shape == (20, q, 3) and q == 2562


def test_watertight_and_consistently_wound(figure):
    _, faces, _ = figure
    directed = _edges(faces)
    undirected, uses = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    assert (uses == 2).all()  # closed manifold: every edge in exactly two triangles
    assert len(np.unique(directed, axis=0)) == len(directed)  # each way once: one winding
    assert len(np.unique(faces)) == 642  # no stray vertices
    # Euler characteristic 2: one closed genus-0 surface.
    assert 642 - len(undirected) + len(faces) == 2


def test_positive_volume_and_no_degenerate_triangles(figure):
    positions, faces, _ = figure
    volumes = [_signed_volume(p, faces) for p in positions]
    assert min(volumes) > 0.3  # the body alone is about 0.33
    np.testing.assert_allclose(volumes, volumes[0], rtol=0.02)  # skinning roughly keeps it
    for p in positions:
        assert _areas(p, faces).min() > 1e-5


@pytest.mark.parametrize("subdivisions, wave", [(2, 60.0), (3, 50.0), (3, -60.0)])
def test_no_self_intersection(subdivisions, wave):
    positions, faces, _ = waving_figure(frames=20, subdivisions=subdivisions, wave=wave)
    for k in (0, 3, 5, 10, 15, 17):  # rest, on the way, arm up, rest again, arm down
        assert _edge_triangle_crossings(positions[k], faces) == 0, k


def test_self_intersection_check_sees_a_crossing():
    # The check itself: waving 90 degrees down pushes the arm into the body.
    positions, faces, _ = waving_figure(frames=20, subdivisions=2, wave=90.0)
    assert _edge_triangle_crossings(positions[15], faces) > 0


def test_arm_waves_body_stays(figure):
    positions, faces, _ = figure
    rest, _, weights = _waving_figure_rig(3)
    displacement = np.linalg.norm(positions - rest, axis=2)
    assert displacement.max() > 0.2
    # The weight-0 vertices (the whole body, the lower half included) don't move, bit for bit.
    still = weights == 0
    assert still.sum() > 300
    lower = rest[:, 2] < 0.0
    assert (rest[still, 0] < 0.3).all() and lower.sum() > 50 and still[lower].all()
    assert (rest[rest[:, 0] < 0.25, :] == positions[:, rest[:, 0] < 0.25, :]).all()
    assert (positions[:, still] == rest[still]).all()
    assert (weights >= 0).all() and (weights <= 1).all() and (weights == 1).sum() > 50
    # Frame 5 of 20 is the arm raised by `wave`: the outer arm turned rigidly about the shoulder.
    theta = math.radians(50.0)
    rigid = weights == 1
    rot = np.array(
        [[math.cos(theta), 0, -math.sin(theta)], [0, 1, 0], [math.sin(theta), 0, math.cos(theta)]]
    )
    expect = (rest[rigid] - _FIGURE_SHOULDER) @ rot.T + _FIGURE_SHOULDER
    np.testing.assert_allclose(positions[5, rigid], expect, atol=1e-12)
    tip = np.argmax(rest[:, 0])
    assert positions[5, tip, 2] > rest[tip, 2] + 0.3  # up
    assert positions[15, tip, 2] < rest[tip, 2] - 0.3  # down
    np.testing.assert_allclose(positions[10], rest, atol=1e-12)  # sin(pi) ~ 0: back at rest


def test_wave_zero_is_still():
    positions, _, _ = waving_figure(frames=4, subdivisions=2, wave=0.0)
    assert (positions == positions[0]).all()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"frames": 0},
        {"frames": -3},
        {"frames": 2.5},
        {"frames": True},
        {"frames": "20"},
        {"subdivisions": -1},
        {"subdivisions": 7},
        {"subdivisions": 1.5},
        {"wave": float("nan")},
        {"wave": float("inf")},
        {"wave": "big"},
        {"wave": None},
    ],
)
def test_bad_arguments(kwargs):
    with pytest.raises(se.ShadeEditError):
        waving_figure(**kwargs)


def test_write_sequence_bad_input(tmp_path):
    positions, faces, _ = waving_figure(frames=2, subdivisions=1)
    with pytest.raises(se.ShadeEditError):
        write_sequence(tmp_path, positions[0], faces)  # one frame without its frame axis
    with pytest.raises(se.ShadeEditError):
        write_sequence(tmp_path, positions, faces, pattern="same.ply")


def test_write_sequence_loads_in_mitsuba(tmp_path):
    positions, faces, _ = waving_figure(frames=3, subdivisions=2)
    paths = write_sequence(tmp_path / "seq", positions, faces)
    assert [p.name for p in paths] == ["frame_0000.ply", "frame_0001.ply", "frame_0002.ply"]
    previous = mi.variant()
    mi.set_variant("llvm_ad_rgb")
    try:
        for k, path in enumerate(paths):
            mesh = mi.load_dict({"type": "ply", "filename": str(path)})
            assert mesh.vertex_count() == positions.shape[1] == 162
            assert mesh.face_count() == len(faces)
            params = mi.traverse(mesh)
            loaded = np.array(params["vertex_positions"]).reshape(-1, 3)
            np.testing.assert_array_equal(loaded, positions[k].astype(np.float32))
            np.testing.assert_array_equal(np.array(params["faces"]).reshape(-1, 3), faces)
    finally:
        if previous:
            mi.set_variant(previous)
