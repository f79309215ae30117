"""What an edit means on a mesh, checked against analytic references and by what it must do.

On a mesh every edit moves points along the surface in its chart (a discrete exponential map
around its origin, ``geometry.chart``): on a flat mesh the chart is the plane itself, so an
edit is exactly the paper's planar formula (reference.py, from the formulas); on a cylinder
(developable) it is the unrolled plane, to the chart's discretisation. Everywhere: B is
carried exactly to A, the lookup lies on the surface, it is the same seen from either face of
an edge (no tear), and it never reaches another part of the mesh.
"""

from __future__ import annotations

import numpy as np
import pytest
import reference as ref

from mi_shadeedit.edits import Drag, Edits, Rotate, Scale, Split, Square
from mi_shadeedit.edits.evaluate import lookup, place
from mi_shadeedit.geometry import SurfacePoints
from mi_shadeedit.geometry.chart import build_chart, walk_numpy
from mi_shadeedit.geometry.generate import lumpy_sphere, two_parts
from mi_shadeedit.geometry.mesh import MeshSurface
from mi_shadeedit.geometry.rough import ROUGH, plate
from mi_shadeedit.geometry.walking import walk_dr


def _surface_points(surface, rng, count, faces=None):
    faces = surface.live_faces if faces is None else faces
    f = rng.choice(faces, count)
    b = rng.dirichlet((1, 1, 1), count)
    p = np.einsum("ij,ijk->ik", b, surface.positions[surface.faces[f]])
    return SurfacePoints(p, f, b)


@pytest.fixture(scope="module")
def flat():
    p, f, n = plate(n=6, size=4.0, jitter=0.35)
    return MeshSurface(p, f, n, name="plate")


EDITS_2D = [
    Drag((0.1, 0.2, 0.0), (-0.2, -0.1, 0.0), radius=0.9),
    Drag((0.3, -0.2, 0.0), (0.2, 0.1, 0.0), radius=0.7, distance="euclidean"),
    Scale((0.0, 0.1, 0.0), 1.5, 0.8),
    Rotate((-0.1, 0.0, 0.0), 35.0, 0.9),
    Split((0.1, 0.1, 0.0), (1.0, 0.3, 0.0), 0.3, 0.8),
    Square((0.0, 0.0, 0.0), (0.6, 1.0, 0.0), 0.8, 0.7),
]


@pytest.mark.parametrize("mode", ["sequential", "paper"])
def test_on_a_flat_mesh_edits_are_the_papers_planar_formulas(flat, mode):
    rng = np.random.default_rng(0)
    points = _surface_points(flat, rng, 3000)
    points = points.take(np.abs(points.p[:, :2]).max(axis=1) < 1.2)  # off the plate's rim
    stack = EDITS_2D if mode == "sequential" else [e for e in EDITS_2D if e.type == "drag"]
    got = lookup(stack, points, flat, mode).p

    def in_plane(y):
        return np.concatenate([y[:, :2], np.zeros((len(y), 1))], 1)

    def up(p):
        return np.array([0.0, 0.0, 1.0])

    want = ref.lookup_edits(points.p, [e.to_dict() for e in stack], in_plane, up, mode)
    assert np.abs(got - want).max() < 1e-9


def test_on_a_flat_mesh_the_chart_is_the_plane_and_walks_land_exactly(flat):
    rng = np.random.default_rng(1)
    points = _surface_points(flat, rng, 2000)
    origin = flat.project(np.array([[0.2, -0.3, 0.0]]))
    chart = build_chart(flat.topology, int(origin.face[0]), origin.bary[0], (1.0, 0.0, 0.0),
                        10.0)
    u = chart.coords(points)
    np.testing.assert_allclose(u, points.p[:, :2] - [0.2, -0.3], atol=1e-12)
    move = rng.uniform(-0.4, 0.4, (len(points), 2))
    target = u + move
    inside = np.abs(points.p[:, :2] + move).max(axis=1) < 1.9
    landed = chart.carry(points, u, move)
    np.testing.assert_allclose(landed.p[inside, :2], (points.p[:, :2] + move)[inside],
                               atol=1e-12)
    # Walks that would leave the plate stop on its rim.
    assert np.abs(landed.p[~inside, :2]).max() <= 2.0 + 1e-12
    face, bary, _ = walk_numpy(chart, points.face, points.bary, target)
    assert np.array_equal(face, landed.face) and np.abs(bary - landed.bary).max() < 1e-12


def _cylinder(radius=0.5, height=3.0, around=64, rings=24):
    a = np.linspace(0, 2 * np.pi, around, endpoint=False)
    z = np.linspace(-height / 2, height / 2, rings + 1)
    aa, zz = np.meshgrid(a, z)
    p = np.stack([radius * np.cos(aa), radius * np.sin(aa), zz], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings), np.arange(around), indexing="ij")
    v0, v1 = i * around + j, i * around + (j + 1) % around
    v2, v3 = (i + 1) * around + (j + 1) % around, (i + 1) * around + j
    f = np.concatenate([np.stack([v0, v1, v2], -1).reshape(-1, 3),
                        np.stack([v0, v2, v3], -1).reshape(-1, 3)])
    n = p.copy()
    n[:, 2] = 0
    return MeshSurface(p, f, n / radius, name="cylinder"), radius


def test_on_a_cylinder_a_drag_moves_along_the_unrolled_surface():
    cyl, radius = _cylinder()
    a = np.array([radius, 0.0, 0.3])
    theta = 0.5
    b = np.array([radius * np.cos(theta), radius * np.sin(theta), 0.0])
    a, b = cyl.project(a[None]).p[0], cyl.project(b[None]).p[0]
    drag = Drag(tuple(a), tuple(b), radius=1.0)
    rng = np.random.default_rng(2)
    points = _surface_points(cyl, rng, 3000)

    def unroll(p):  # arc length about the axis from a's angle, and height
        ang = np.arctan2(p[:, 1], p[:, 0]) - np.arctan2(a[1], a[0])
        return np.stack([radius * np.angle(np.exp(1j * ang)), p[:, 2]], 1)

    u = unroll(points.p)
    ub = unroll(b[None])[0]
    w = ref.wendland(np.linalg.norm(u - ub, axis=1), drag.radius)
    near = (np.abs(u[:, 0]) < 0.6 * np.pi * radius) & (np.abs(u[:, 1]) < 1.0)
    want = u + w[:, None] * (unroll(a[None])[0] - ub)
    got = unroll(lookup([drag], points, cyl).p)
    # The chart of the 64-sided prism is its unrolling up to the discretisation.
    assert np.abs(got - want)[near].max() < 2e-3 * drag.radius


def test_the_dr_jit_walk_is_the_numpy_walk():
    p, f, n = lumpy_sphere(4)
    s = MeshSurface(p, f, n)
    rng = np.random.default_rng(3)
    origin = s.project(np.array([[0.0, -1.0, 0.2]]))
    chart = build_chart(s.topology, int(origin.face[0]), origin.bary[0], None, 1.0)
    points = _surface_points(s, rng, 4000, faces=chart.faces)
    target = chart.coords(points) + rng.uniform(-0.3, 0.3, (len(points), 2))
    f1, b1, s1 = walk_numpy(chart, points.face, points.bary, target)
    f2, b2, s2 = walk_dr(chart, points.face, points.bary, target)
    assert np.array_equal(f1, f2) and np.array_equal(s1, s2) and s1.max() > 5
    assert np.abs(b1 - b2).max() < 1e-12


ROUGH_MESHES = list(ROUGH) + ["two_parts"]


def _rough(name):
    if name == "two_parts":
        p, f, n = two_parts(gap=0.05)
    else:
        p, f, n = ROUGH[name]()
    return MeshSurface(p, f, n, name=name)


def _drag_near(surface, rng):
    """A drag of a tenth of the size from a random vertex, with the default radius."""
    v = surface.positions[rng.integers(len(surface.positions))]
    a = surface.project(v[None]).p[0]
    step = rng.normal(size=3)
    b = surface.project((a + 0.1 * surface.size * step / np.linalg.norm(step))[None]).p[0]
    length = surface.drag_length(a, b)
    return Drag(tuple(a), tuple(b), radius=3 * length)


@pytest.mark.parametrize("name", ROUGH_MESHES)
def test_b_goes_to_a_on_the_surface_without_a_tear(name):
    s = _rough(name)
    rng = np.random.default_rng(4)
    for _ in range(3):
        drag = _drag_near(s, rng)
        b = s.project(np.asarray(drag.target)[None])
        assert np.abs(lookup([drag], b, s).p - drag.source).max() < 1e-9 * s.size
        # The lookup lies on the mesh.
        points = _surface_points(s, rng, 2000)
        looked = lookup([drag], points, s)
        assert s.distance(looked.p).max() < 1e-9 * s.size
        # The same point seen from either face of each edge looks up the same point: the
        # walks agree across every edge (no tear).
        topo = s.topology
        half = np.flatnonzero(topo.neighbor.ravel() >= 0)
        half = rng.choice(half, min(600, len(half)), replace=False)
        f, k = half // 3, half % 3
        g, kg = topo.neighbor.ravel()[half] // 3, topo.neighbor.ravel()[half] % 3
        t = rng.uniform(0.05, 0.95, len(half))
        bf = np.zeros((len(half), 3))
        bf[np.arange(len(half)), (k + 1) % 3] = 1 - t
        bf[np.arange(len(half)), (k + 2) % 3] = t
        bg = np.zeros_like(bf)
        same = topo.consistent.ravel()[half]
        bg[np.arange(len(half)), np.where(same, (kg + 2) % 3, (kg + 1) % 3)] = 1 - t
        bg[np.arange(len(half)), np.where(same, (kg + 1) % 3, (kg + 2) % 3)] = t
        pf = np.einsum("ij,ijk->ik", bf, s.positions[s.faces[f]])
        from_f = lookup([drag], SurfacePoints(pf, f, bf), s).p
        from_g = lookup([drag], SurfacePoints(pf.copy(), g, bg), s).p
        assert np.abs(from_f - from_g).max() < 1e-6 * s.size


def test_an_edit_never_reaches_another_part_of_the_mesh():
    s = _rough("two_parts")
    left = s.positions[:, 0] < 0
    b = s.positions[np.argmax(np.where(left, s.positions[:, 0], -np.inf))]  # at the gap
    a = s.project((b + (0, 0, 0.15))[None]).p[0]
    rest = s.vertex_points()
    for distance in ("surface", "euclidean", "geodesic"):
        drag = Drag(tuple(a), tuple(b), radius=0.4, distance=distance)
        looked = lookup([drag], rest, s).p
        moved = np.any(looked != rest.p, axis=1)
        assert moved[left].any() and not moved[~left].any(), distance
    with pytest.raises(Exception, match="not on the part"):
        place(Drag(tuple(a), tuple(s.positions[~left][0]), radius=0.4), s)


@pytest.mark.parametrize("name", ["finger", "c_shape", "washer"])
def test_charts_trust_only_faces_wound_as_their_origin(name):
    s = _rough(name)
    rng = np.random.default_rng(5)
    for _ in range(4):
        at = _surface_points(s, rng, 1)
        chart = build_chart(s.topology, int(at.face[0]), at.bary[0], None, s.size)
        c = chart.corners
        area = ((c[:, 1, 0] - c[:, 0, 0]) * (c[:, 2, 1] - c[:, 0, 1])
                - (c[:, 1, 1] - c[:, 0, 1]) * (c[:, 2, 0] - c[:, 0, 0]))
        assert (area > 0).all() and int(at.face[0]) in chart.faces


def test_points_far_off_project_exactly_or_refuse_in_one_line():
    # The sphere projects exactly however far; a mesh refuses what it cannot.
    assert Edits([]).lookup([[1e300, 0.0, 0.0], [0.0, -3e-300, 0.0]]).tolist() == [
        [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
    s = _rough("finger")
    with pytest.raises(Exception, match="too far") as e:
        Edits([]).lookup([[1e300, 0.0, 0.0]], s)
    assert "\n" not in str(e.value)


def test_charts_held_within_one_budget_and_made_again_the_same(monkeypatch):
    """A mesh keeps its charts within one budget (the placed edits holding a chart the
    surface let go of go too), room is made before a new chart is built, and an edit whose
    chart was let go looks up exactly what it did (its chart is made again, bit for bit)."""
    import gc
    import weakref


    surface = MeshSurface(*lumpy_sphere(3, amplitude=0.12, seed=1), name="lumpy")
    rng = np.random.default_rng(5)
    points = _surface_points(surface, rng, 2000)
    a, b, c = surface.project_np([[0.0, 0.0, 1.0], [0.1, 0.2, 1.0], [1.0, 0.0, 0.0]])
    first, second = Drag(a, b, radius=0.5), Drag(c, b + (c - a), radius=0.5)
    before = lookup([first], points, surface).p
    chart = weakref.ref(place(first, surface).chart)
    size = chart().nbytes
    # Room for one chart: the second's is built after the first's was let go.
    monkeypatch.setattr(MeshSurface, "CHART_BUDGET", int(1.5 * size))
    held_while_building = []
    import mi_shadeedit.geometry.mesh as mesh_module

    original = mesh_module.build_chart

    def build(*args, **kwargs):
        gc.collect()
        held_while_building.append(chart() is not None)
        return original(*args, **kwargs)

    monkeypatch.setattr(mesh_module, "build_chart", build)
    place(second, surface)
    gc.collect()
    assert held_while_building and not any(held_while_building)
    assert chart() is None  # neither the surface nor the placed edits hold it
    assert surface.keeps_chart(place(second, surface).chart)
    again = lookup([first], points, surface).p  # its chart made again
    np.testing.assert_array_equal(again, before)


def test_a_chart_that_falls_short_is_let_go_before_the_larger_one_is_built(monkeypatch):
    """Where a chart does not reach far enough (on a latitude-longitude grid, paths along
    edges run longer than distances in the chart), the larger one replaces it: neither the
    surface nor the edit being placed holds the short one while the larger is built (at 1e6
    vertices that was half the mesh's chart beside the build of one over more). The lookup
    does not depend on what was kept before: a surface holding a short chart about the same
    origin gives it bit for bit."""
    import gc
    import weakref

    import mi_shadeedit.geometry.mesh as mesh_module
    from mi_shadeedit.geometry.generate import _lump
    from mi_shadeedit.geometry.uvsphere import uv_sphere

    d, _, _, faces = uv_sphere((80, 40))
    positions = d * (1.0 + 0.15 * _lump(d, 0))[:, None]

    def setup():
        surface = MeshSurface(positions, faces, name="lumpy grid")
        a, b = surface.project_np([[0.3, 0.2, 1.0], [0.45, 0.3, 1.0]])
        return surface, a, b

    surface, a, b = setup()
    points = _surface_points(surface, np.random.default_rng(2), 2000)
    built, alive_while_building = [], []
    original = mesh_module.build_chart

    def build(*args, **kwargs):
        gc.collect()
        alive_while_building.append(sum(ref() is not None for ref in built))
        chart = original(*args, **kwargs)
        built.append(weakref.ref(chart))
        return chart

    monkeypatch.setattr(mesh_module, "build_chart", build)
    looked = lookup([Drag(a, b, radius=0.45)], points, surface)
    assert len(built) >= 2, "the case must make a chart that falls short"
    assert alive_while_building == [0] * len(built)
    assert surface.keeps_chart(place(Drag(a, b, radius=0.45), surface).chart)

    fresh, a, b = setup()
    lookup([Drag(a, b, radius=0.1)], points, fresh)  # keeps a short chart about A
    again = lookup([Drag(a, b, radius=0.45)], points, fresh)
    np.testing.assert_array_equal(again.p, looked.p)
    np.testing.assert_array_equal(again.face, looked.face)


def test_a_charts_graph_is_scipys_own_and_its_pointer_jumping_blockwise_the_same(monkeypatch):
    """The chart's edge graph written straight into CSR arrays is what scipy's COO
    conversion makes (the same arrays, so Dijkstra breaks ties alike), and pointer jumping
    a block at a time gives the same chart, bit for bit, as in one block."""
    from scipy.sparse import csr_matrix

    import mi_shadeedit.geometry.chart as chart_module

    surface = MeshSurface(*lumpy_sphere(4), name="lumpy")
    topo = surface.topology
    rng = np.random.default_rng(2)
    for cand in (np.arange(len(topo.positions)),
                 np.sort(rng.choice(len(topo.positions), 700, replace=False))):
        m = len(cand)
        row, col, data = topo.subgraph(cand)
        lc, w0 = rng.choice(m, 3, replace=False), rng.random(3)
        scipys = csr_matrix((np.concatenate([data, w0, w0]),
                             (np.concatenate([row, np.full(3, m), lc]),
                              np.concatenate([col, lc, np.full(3, m)]))), shape=(m + 1, m + 1))
        ours = chart_module._graph_with_source(row, col, data, m, lc, w0)
        for name in ("indptr", "indices", "data"):
            np.testing.assert_array_equal(getattr(ours, name), getattr(scipys, name), name)
            assert getattr(ours, name).dtype == getattr(scipys, name).dtype

    def coords(block):
        monkeypatch.setattr(chart_module, "JUMP_BLOCK", block)
        return MeshSurface(*lumpy_sphere(4), name="lumpy").chart(
            surface.positions[10], None, 1.0).vertex_coords

    whole = coords(1 << 20)
    assert len(whole) > 500  # many blocks of 97
    np.testing.assert_array_equal(coords(97), whole)
