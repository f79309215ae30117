"""The edit maths against the numpy reference, for random stacks (hypothesis), and files."""

import json

import numpy as np
import pytest
import reference as ref
from conftest import SPHERE_XML
from hypothesis import given, settings
from hypothesis import strategies as st

import mi_shadeedit as se


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


unit_vectors = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.2)


@st.composite
def drags(draw):
    a = _unit(draw(unit_vectors))
    step = np.asarray(draw(st.tuples(*[st.floats(-0.3, 0.3)] * 3)))
    b = _unit(a + step) if draw(st.booleans()) else a.copy()  # zero-length drags too
    length = np.linalg.norm(a - b)
    # Radii where the warp does not fold (|D| < r / 2.2): there float32 and float64 agree.
    radius = draw(st.floats(max(2.5 * length, 0.05), 2.0))
    kernel = draw(st.sampled_from(["wendland", "inverse"]))
    return se.Drag(tuple(a), tuple(b), kernel=kernel, radius=radius)


POINTS = np.random.default_rng(0).normal(size=(3000, 3))
POINTS /= np.linalg.norm(POINTS, axis=1, keepdims=True)


@settings(max_examples=60, deadline=None)
@given(st.lists(drags(), max_size=6), st.sampled_from(["sequential", "paper"]))
def test_lookup_matches_numpy_reference(stack, mode):
    edits = se.Edits(list(stack), mode=mode)
    got = edits.lookup(POINTS)
    fn = ref.lookup_sequential if mode == "sequential" else ref.lookup_paper
    want = fn(POINTS, [g.to_dict() for g in stack])
    assert np.isfinite(got).all()
    assert np.abs(np.linalg.norm(got, axis=1) - 1).max() < 1e-5  # on the surface
    # Composition amplifies rounding by the warps' Lipschitz constants (< 2 each here).
    assert np.abs(got - want).max() < 1e-5 * 2 ** len(stack) + 1e-5


@settings(max_examples=30, deadline=None)
@given(st.lists(drags(), max_size=4), unit_vectors, st.sampled_from(["sequential", "paper"]))
def test_zero_length_drag_changes_nothing(stack, p, mode):
    a = tuple(_unit(p))
    before = se.Edits(list(stack), mode=mode).lookup(POINTS)
    after = se.Edits(list(stack) + [se.Drag(a, a, radius=0.5)], mode=mode).lookup(POINTS)
    assert np.array_equal(before, after)


def test_newest_drag_maps_target_to_what_source_showed():
    # Sequential: L(B_n) equals the previous stack's L(A_n).
    first = se.Drag((0, -1, 0), tuple(_unit((0.3, -1, 0.1))), radius=0.9)
    second = se.Drag(tuple(_unit((0.2, -1, 0.3))), tuple(_unit((-0.2, -1, 0.0))), radius=1.0)
    edits = se.Edits([first])
    want = edits.lookup(np.array([second.source]))
    edits.push(second)
    got = edits.lookup(np.array([second.target]))
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_kernels_as_written():
    d = np.linspace(0, 2, 9)
    w = se.Edits([se.Drag((0, 0, 1), (0, 0, 1), radius=1.0)])  # only to reach the variant
    assert len(w) == 1
    import drjit as dr
    import mitsuba as mi

    from mi_shadeedit.edits import inverse, wendland

    np.testing.assert_allclose(np.array(wendland(mi.Float(d), mi.Float(1.0))),
                               np.where(d < 1, (1 - d) ** 4 * (1 + 4 * d), 0), atol=1e-6)
    np.testing.assert_allclose(np.array(inverse(mi.Float(d), mi.Float(0.5))),
                               np.minimum(1, 0.5 / np.maximum(d, 1e-9)), atol=1e-6)
    assert dr.all(wendland(mi.Float(1.0), mi.Float(1.0)) == 0)


def test_undo_redo_stack():
    e = se.Edits()
    g1 = se.Drag((0, 0, 1), (0, 0.1, 0.99))
    g2 = se.Drag((1, 0, 0), (0.99, 0.1, 0))
    e.push(g1)
    e.push(g2)
    assert e.undo() == g2 and e.drags == [g1]
    assert e.redo() == g2 and e.drags == [g1, g2]
    assert e.redo() is None
    e.undo()
    e.push(g1)  # a new drag clears the redo history
    assert e.redo() is None
    assert se.Edits().undo() is None


def test_undo_restores_the_previous_image_exactly():
    s = se.Session(SPHERE_XML, width=64, height=64)
    s.drag((-0.2, -0.95, 0.2), (0.1, -0.97, 0.0), radius=0.6)
    one = s.render(spp=2, seed=4)
    s.drag((0.5, -0.8, -0.3), (0.3, -0.9, -0.3))
    two = s.render(spp=2, seed=4)
    assert not np.array_equal(one, two)
    s.undo()
    assert np.array_equal(s.render(spp=2, seed=4), one)
    s.redo()
    assert np.array_equal(s.render(spp=2, seed=4), two)
    s.undo()
    s.undo()
    unedited = se.Session(SPHERE_XML, width=64, height=64).render(spp=2, seed=4)
    assert np.array_equal(s.render(spp=2, seed=4), unedited)


def test_edit_file_round_trip(tmp_path):
    e = se.Edits([se.Drag((0, 0, 1), (0, 0.1, 0.99), kernel="inverse", radius=0.4)], "paper")
    path = tmp_path / "e.json"
    e.save(path)
    data = json.loads(path.read_text())
    assert data == {"version": 2, "mode": "paper", "edits": [
        {"type": "drag", "source": [0, 0, 1], "target": [0, 0.1, 0.99], "kernel": "inverse",
         "radius": 0.4}]}
    back = se.load_edits(path)
    assert back.drags == e.drags and back.mode == "paper"


def test_session_save_and_load_edits(tmp_path):
    s = se.Session(SPHERE_XML, width=48, height=48)
    s.drag((-0.2, -0.95, 0.2), (0.1, -0.97, 0.0), radius=0.6)
    image = s.render(spp=1)
    s.save_edits(tmp_path / "e.json")
    t = se.Session(SPHERE_XML, width=48, height=48)
    t.load_edits(tmp_path / "e.json")
    assert np.array_equal(t.render(spp=1), image)


@pytest.mark.parametrize("mode", ["sequential", "paper"])
def test_default_surface_is_the_unit_sphere(mode):
    e = se.Edits([se.Drag((0, -1, 0), tuple(_unit((0.2, -1, 0))), radius=0.8)], mode)
    np.testing.assert_allclose(e.lookup(POINTS[:10]), e.lookup(POINTS[:10], se.Sphere()))
    big = se.Sphere((1, 2, 3), 2.0)
    pts = 2.0 * POINTS[:200] + np.array([1, 2, 3])
    f = ref.lookup_sequential if mode == "sequential" else ref.lookup_paper
    dr_ = [se.Drag(tuple(2.0 * np.array(g.source) + [1, 2, 3]),
                   tuple(2.0 * np.array(g.target) + [1, 2, 3]), radius=1.6) for g in e.drags]
    got = se.Edits(dr_, mode).lookup(pts, big)
    want = f(pts, [g.to_dict() for g in dr_], c=(1, 2, 3), r=2.0)
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_paper_mode_drags_default_to_the_papers_kernel():
    s = se.Session(SPHERE_XML, width=16, height=16, mode="paper")
    assert s.drag((0, -1, 0), tuple(_unit((0.2, -1, 0)))).kernel == "inverse"
    t = se.Session(SPHERE_XML, width=16, height=16)
    assert t.drag((0, -1, 0), tuple(_unit((0.2, -1, 0)))).kernel == "wendland"
    assert t.drag((0, -1, 0), tuple(_unit((0.2, -1, 0))), kernel="inverse").kernel == "inverse"


def _random_drags(p, surface, count: int, seed: int) -> list:
    """``count`` short drags from random vertices of ``p``, radii 0.15-0.4."""
    rng = np.random.default_rng(seed)
    drags = []
    for _ in range(count):
        a = p[rng.integers(len(p))]
        b = surface.project_np((a + rng.normal(scale=0.06, size=3))[None])[0]
        drags.append(se.Drag(a, b, radius=float(rng.uniform(0.15, 0.4))))
    return drags


def test_stacks_kept_as_rows_come_back_bit_for_bit():
    # Older kept stacks are stored as the rows where they differ from a whole neighbour;
    # undoing, redoing and branching must give exactly the lookup of a field that keeps
    # every one whole.
    from mi_shadeedit.edits.field import LookupField, State
    from mi_shadeedit.geometry.generate import lumpy_sphere
    from mi_shadeedit.geometry.mesh import MeshSurface

    p, f, n = lumpy_sphere(3)
    surface = MeshSurface(p, f, n)
    rows = LookupField(surface, surface.vertex_points(), surface.normals, f)
    whole = LookupField(surface, surface.vertex_points(), surface.normals, f)
    whole.WHOLE_STATES = whole.WHOLE_WHILE_EXTENDING = whole.CACHED_STATES
    drags = _random_drags(p, surface, 7, seed=2)
    history = [drags[:k] for k in range(1, 8)] + [drags[:k] for k in (6, 5, 4, 3, 5, 7, 2)]
    history += [[*drags[:3], drags[6]], drags[:4]]  # a branch, then back
    stored_as_rows = lattice_parts = 0
    for stack in history:
        for exact in (False, True):
            a, b = rows.state(stack, exact=exact), whole.state(stack, exact=exact)
            assert np.array_equal(a.p, b.p) and np.array_equal(a.n, b.n), len(stack)
            # ... and their lattices, kept as the part on the faces where they differ.
            if exact:
                for name in ("faces", "res", "offset", "p", "n", "checked"):
                    assert np.array_equal(getattr(a.lattice, name),
                                          getattr(b.lattice, name)), (len(stack), name)
        kept = [e for k, e in rows._cache.items() if k != ()]
        assert len([e for e in kept if isinstance(e, State) and e.whole]) \
            <= rows.WHOLE_STATES + 1
        stored_as_rows += len(kept) - len([e for e in kept if isinstance(e, State) and e.whole])
        lattice_parts += sum(getattr(e, "lattice_faces", None) is not None for e in kept)
    assert stored_as_rows > 0 and lattice_parts > 0


@pytest.mark.parametrize("mesh", ["lumpy", "sphere"])
def test_states_made_in_their_bases_arrays_keep_every_value(mesh):
    # A new state is made in its base's arrays (the base keeps the rows where the two
    # differ). Read only by rows, as the renderer reads them, a field working that way must
    # give every stack the values of a field whose states are all read whole (so never
    # lent); and states held from before, read whole afterwards, their own values.
    from mi_shadeedit.edits.field import LookupField
    from mi_shadeedit.geometry.generate import lumpy_sphere
    from mi_shadeedit.geometry.mesh import MeshSurface
    from mi_shadeedit.geometry.surface import SurfacePoints

    p, f, n = lumpy_sphere(3)
    if mesh == "lumpy":
        surface = MeshSurface(p, f, n)
        points = surface.vertex_points()
    else:  # the sphere's own lookup (no folding), on the vertices of a mesh of it
        p = p / np.linalg.norm(p, axis=1, keepdims=True)
        n, surface = p.copy(), se.Sphere()
        points = SurfacePoints(p)
    lent = LookupField(surface, points, n, f)
    whole = LookupField(surface, points, n, f)
    drags = _random_drags(p, surface, 6, seed=5)
    history = [drags[:k] for k in range(1, 7)] + [drags[:k] for k in (5, 3, 4, 6, 2)]
    history += [[*drags[:2], drags[5]], drags[:3]]  # a branch, then back
    every = np.arange(len(p))
    held, lends = [], 0
    for stack in history:
        for exact in (False, True):
            a, b = lent.state(stack, exact=exact), whole.state(stack, exact=exact)
            ap, an = a.take(every)
            assert np.array_equal(ap, b.p) and np.array_equal(an, b.n), len(stack)
            held.append((a, b.p.copy(), b.n.copy()))
        lends += sum(not e.whole for e in lent._cache.values() if hasattr(e, "whole"))
    assert lends > 0  # the lending was exercised, not only the copies
    for a, bp, bn in held:
        assert np.array_equal(a.p, bp) and np.array_equal(a.n, bn)


def test_a_new_state_is_made_with_only_its_base_whole(monkeypatch):
    # A state is 48 bytes a vertex: making one copies its base, so every other kept state
    # must be rows by then (the peak of a long session at 1e6 vertices held one more).
    from mi_shadeedit.edits.field import LookupField, State
    from mi_shadeedit.geometry.generate import lumpy_sphere
    from mi_shadeedit.geometry.mesh import MeshSurface

    p, f, n = lumpy_sphere(2)
    surface = MeshSurface(p, f, n)
    field = LookupField(surface, surface.vertex_points(), surface.normals, f)
    extend, seen = field._extend, []

    def counting(base, key, exact):
        whole = [k for k, e in field._cache.items()
                 if k != () and isinstance(e, State) and e.whole]
        seen.append((whole, base.key))
        return extend(base, key, exact)

    monkeypatch.setattr(field, "_extend", counting)
    rng = np.random.default_rng(4)
    drags = []
    for _ in range(5):
        a = p[rng.integers(len(p))]
        b = surface.project_np((a + rng.normal(scale=0.05, size=3))[None])[0]
        drags.append(se.Drag(a, b, radius=0.3))
        field.state(drags)
    field.state(drags[:2])  # undo three: rebuilt from the longest kept
    assert len(seen) >= 5
    for whole, base in seen:
        assert whole in ([], [base]), (whole, base)
    assert any(whole for whole, _ in seen)


@pytest.mark.parametrize("scene", ["sphere", "knot_torus"])
def test_the_faces_at_vertices_are_every_face_using_them(scene):
    # The vertex-to-faces map (int32 where it fits, also for a mesh surface's int64 faces)
    # finds exactly the faces a brute-force pass over every face finds.
    s = se.Session(scene, width=16, height=16)
    m = s.editable()
    rng = np.random.default_rng(1)
    for count in (1, 7, 200):
        vertices = np.unique(rng.integers(len(m.rest), size=count))
        brute = np.flatnonzero(np.isin(m.faces, vertices).any(axis=1))
        assert np.array_equal(m._faces_of(vertices), brute)
    assert m._vertex_faces[0].dtype == np.int32


def test_a_mesh_keeps_one_copy_of_its_equal_vertex_arrays():
    # The world positions and normals as Mitsuba holds them, the attributes as added, and
    # the rest pose are the same values: one array each (12 MB a copy at 1e6 vertices), and
    # a drag and its undo leave them as they were.
    s = se.Session(SPHERE_XML, width=16, height=16)
    m = s.editable()
    prefix = m.key_position[: -len("vertex_shadeedit_position")]
    world = np.array(s.params[prefix + "vertex_positions"], np.float32).reshape(-1, 3)
    assert m._own_position is m._rest_world[0] is m._world_positions
    assert m._own_position.dtype == np.float32 and np.array_equal(m._own_position, world)
    assert m._own_normal is m.loaded_normals is m._rest_world[1]
    # On the CPU they are Mitsuba's own buffers, not copies (48 bytes a vertex with the faces).
    def address(key):
        return np.asarray(s.params[prefix + key]).ctypes.data
    assert m._own_position.ctypes.data == address("vertex_positions")
    assert m.faces.ctypes.data == address("faces") and m.faces.dtype == np.int32
    assert not m._own_position.flags.writeable and not m.faces.flags.writeable
    kept = m._own_position.copy(), m._own_normal.copy()
    b = np.array([0.3, -1, 0.2])
    s.drag((0, -1, 0), b / np.linalg.norm(b), radius=0.6)
    s.render(spp=1)
    s.undo()
    s.render(spp=1)
    assert np.array_equal(m._own_position, kept[0]) and np.array_equal(m._own_normal, kept[1])


def _sphere_with_drags(count: int, seed: int):
    """The demo's sphere mesh with ``count`` short random drags (radius 0.3) pushed."""
    s = se.Session(SPHERE_XML, width=32, height=32)
    rng = np.random.default_rng(seed)
    for _ in range(count):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        b = a + 0.05 * rng.normal(size=3)
        s.drag(a, b / np.linalg.norm(b), radius=0.3)
    return s


def test_a_drag_in_progress_never_evaluates_its_stack_from_scratch(monkeypatch):
    # Every move of the newest drag extends the cached state of the older ones; none may be
    # evicted while the drag moves (that made each move of a 16-drag stack cost 10x).
    from mi_shadeedit.edits.field import LookupField

    s = _sphere_with_drags(16, seed=3)
    full = []
    real = LookupField._extend
    # Each move extends the cached 16-drag stack by its newest drag: one extension a move.
    monkeypatch.setattr(LookupField, "_extend", lambda self, base, key, exact: full.append(
        len(base.key) - 1) or real(self, base, key, exact))
    source = s.editable().rest[100]
    drag = s.begin_drag(source, radius=0.3)
    for t in np.linspace(0.01, 0.1, 12):
        drag.preview(s.surface.project_np([source + (t, 0, t)])[0])
    drag.commit()
    assert full and set(full) == {16}, full


def test_a_move_looks_its_stack_up_by_the_kept_keys(monkeypatch):
    # A stack's key hashes every edit of it (hundreds late in a session): a move of a drag
    # asks for its stack and the one below several times, and must make one new key (its
    # own newest edit's), finding the others among the kept ones.
    from mi_shadeedit.edits import field

    s = _sphere_with_drags(6, seed=4)
    source = s.editable().rest[100]
    drag = s.begin_drag(source, radius=0.3)
    drag.preview(s.surface.project_np([source + (0.01, 0, 0.01)])[0])
    made = []
    real = field.StackKey.__new__
    monkeypatch.setattr(field.StackKey, "__new__", lambda cls, *a: made.append(1) or
                        real(cls, *a))
    for t in np.linspace(0.02, 0.1, 5):
        drag.preview(s.surface.project_np([source + (t, 0, t)])[0])
    drag.commit()
    assert len(made) == 5, made  # one a move
    kept = s.editable().field
    assert kept._key("sequential", list(s.edits.drags)[:-1]) in kept._cache


def test_a_big_edit_evaluated_a_block_of_points_at_a_time_has_the_same_values(monkeypatch):
    # Blocks bound a big edit's temporaries (tens of MB at 1e6 vertices); each point's
    # lookup is its own, so the vertices and lattices are the same to the bit.
    from mi_shadeedit.edits import lattice

    def computed():
        m = _sphere_with_drags(3, seed=5).editable()
        state = m.field.state(m.shown_drags, m.edits.mode, exact=True)
        return state.p, state.n, state.lattice.p, state.lattice.n, len(state.reached)

    whole = computed()
    monkeypatch.setattr(lattice, "CHUNK", 7)
    blocks = computed()
    assert whole[-1] > 7 * 10  # many blocks
    for a, b in zip(whole, blocks, strict=True):
        assert np.array_equal(a, b)
