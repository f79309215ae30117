"""The highlight operators (scale, rotate, split, square): their warps against the numpy
reference (reference.py, written from the definitions), on spheres, on a generated mesh and per
shading point on Mitsuba's analytic sphere; compact support; files; undo/redo; and what each
does to the rendered highlight of scenes/sphere.xml."""

from __future__ import annotations

import json

import drjit as dr
import meshscene as ms
import mitsuba as mi
import numpy as np
import pytest
import reference as ref
from conftest import ROOT, SPHERE_XML, positions, reference_render
from scipy import ndimage

import mi_shadeedit as se
from mi_shadeedit.edits import EditFile, Edits, Rotate, Scale, Split, Square
from mi_shadeedit.edits.analytic import lookup_dr
from mi_shadeedit.geometry.generate import torus
from mi_shadeedit.geometry.meshio import write_ply

KINDS = ("scale", "rotate", "split", "square")
MODES = ("sequential", "paper")
ANALYTIC_XML = ROOT / "tests" / "data" / "analytic_sphere.xml"


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _operator(kind, center, rng, radius=None, kernel=None):
    """An operator of ``kind`` about ``center`` with parameters drawn from ``rng``."""
    center = tuple(float(v) for v in center)
    radius = float(rng.uniform(0.5, 1.2)) if radius is None else radius
    kernel = kernel or str(rng.choice(["wendland", "inverse"]))
    direction = tuple(rng.normal(size=3))
    if kind == "scale":
        return Scale(center, float(rng.choice([rng.uniform(0.5, 0.9), rng.uniform(1.2, 2.0)])),
                     radius, kernel)
    if kind == "rotate":
        return Rotate(center, float(rng.uniform(-120, 120)), radius, kernel)
    if kind == "split":
        return Split(center, direction, float(rng.uniform(0.05, 0.4)), radius, kernel)
    return Square(center, direction, radius, float(rng.uniform(0.3, 1.0)), kernel)


def _stack(kind, rng, surface_point):
    """Two operators of ``kind`` and a drag between them: what composes with what."""
    c1, c2, a = (surface_point(_unit(rng.normal(size=3) + (0, -2, 0))) for _ in range(3))
    b = surface_point(_unit(np.asarray(a) + 0.15 * rng.normal(size=3)))
    drag = se.Drag(tuple(a), tuple(b), radius=0.8)
    return [_operator(kind, c1, rng), drag, _operator(kind, c2, rng)]


RNG_POINTS = np.random.default_rng(0).normal(size=(2000, 3))
UNIT = RNG_POINTS / np.linalg.norm(RNG_POINTS, axis=1, keepdims=True)


# ----------------------------------------------------------------- the maths
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind", KINDS)
def test_operator_lookup_matches_the_reference_on_a_sphere(kind, mode):
    c, r = np.array([0.2, -0.1, 0.3]), 1.7  # not the unit sphere: C + r n, not n
    sphere = se.Sphere(tuple(c), r)
    rng = np.random.default_rng(KINDS.index(kind))
    stack = _stack(kind, rng, lambda u: c + r * u)
    points = c + r * UNIT
    got = Edits(stack, mode).lookup(points, sphere)
    want = ref.lookup_edits(points, [g.to_dict() for g in stack], *ref.sphere_surface(c, r),
                            mode)
    assert np.abs(np.linalg.norm(got - c, axis=1) - r).max() < 1e-12  # on the surface
    assert np.abs(got - points).max() > 0.05  # it did something
    assert np.abs(got - want).max() < 1e-9


# On meshes the operators work in their charts: tests/test_charts.py checks them against the
# planar formulas on a flat mesh.


def test_operators_on_an_editable_mesh_write_the_reference_lookup(tmp_path):
    """The Session path (incremental field, a k-d tree past 4,096 vertices, attributes)."""
    p, f, n = torus(1.0, 0.4, (96, 48))
    write_ply(tmp_path / "torus.ply", p, f, normals=n)
    s = se.Session(ms.write_scene(tmp_path, tmp_path / "torus.ply", name="torus", size=32))
    m = s.editable()
    V = m.rest
    front = np.array([0.0, -1.4, 0.0])
    c = V[np.argsort(np.linalg.norm(V - front, axis=1))[[0, 40, 80, 120]]]
    s.edit(Scale(tuple(c[0]), 1.5, 0.5))
    s.edit({"type": "rotate", "center": list(c[1]), "angle": 70, "radius": 0.5})
    s.edit(Square(tuple(c[3]), (1, 0, 1), 0.5))
    # Newest: each edit reads the ones below it from their stored lookup (lattices), which
    # across a split's jump is right to a lattice sub-triangle only.
    s.edit(Split(tuple(c[2]), (1, 0, 0), 0.1, 0.4))
    got = np.array(s.params[m.key_position]).reshape(-1, 3)
    assert np.any(got != np.float32(V), axis=1).mean() > 0.05
    # The attributes are the host lookup (float32), and the normals there.
    from mi_shadeedit.edits.evaluate import lookup

    looked = lookup(s.edits.drags, m.field.rest, m.surface)
    p_field, n_field = m.field.evaluate(s.edits.drags, s.edits.mode)
    assert np.abs(got - p_field).max() < 1e-6  # float32 of the stored lookup
    # The stored lookup is the exact composition, to the lattices' tolerance.
    assert np.abs(p_field - looked.p).max() < 2e-3
    assert np.abs(looked.p - s.edits.lookup(V, m.surface)).max() < 1e-9
    n_got = np.array(s.params[m.key_normal]).reshape(-1, 3)
    moved = np.any(looked.p != V, axis=1)
    cos = np.sum(n_got[moved] * m.surface.normal(looked.take(moved)), 1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0


@pytest.mark.parametrize("mode", MODES)
def test_dr_jit_lookup_of_operators_matches_the_host(mode):
    rng = np.random.default_rng(3)
    stack = [g for kind in KINDS for g in _stack(kind, rng, lambda u: u)]
    x = mi.Point3f(*UNIT.T.astype(np.float32))
    got = np.array(lookup_dr(stack, mode, x, se.Sphere())).T
    want = Edits(stack, mode).lookup(np.float32(UNIT).astype(np.float64))
    assert np.abs(got - want).max() < 1e-5


@pytest.mark.parametrize("mode", MODES)
def test_new_operator_values_kinds_and_counts_compile_nothing(mode):
    """One kernel serves any stack: the warp of each record is read, not traced."""
    from mi_shadeedit.kernels import KernelLog

    x = mi.Point3f(*UNIT.T.astype(np.float32))
    dr.eval(x)

    def stack(seed):
        rng = np.random.default_rng(seed)
        kinds = [str(k) for k in rng.permutation(KINDS)]
        return [g for kind in kinds for g in _stack(kind, rng, lambda u: u)][: 4 + seed]

    dr.eval(lookup_dr(stack(0), mode, x, se.Sphere()))  # warm-up
    with KernelLog() as k:
        for seed in (1, 2, 3):
            dr.eval(lookup_dr(stack(seed), mode, x, se.Sphere()))
    assert k.launches >= 3 and k.compiled == 0 and k.disk_hits == 0, k


def test_analytic_sphere_shades_operators_exactly_per_pixel():
    s = se.Session(ANALYTIC_XML, width=96, height=96)
    c = (-0.25, -0.93, 0.27)  # near the highlight
    s.edit(Scale(c, 1.5, 0.9))
    s.drag((-0.18, -0.967, 0.18), (0.051, -0.997, -0.051), radius=0.8)
    s.edit(Rotate(c, 60, 1.0))
    s.edit(Split(c, (1, 0, 0.3), 0.25, 0.9, kernel="inverse"))
    s.edit(Square(c, (1, 0, 0), 0.8))
    dicts = [g.to_dict() for g in s.edits.drags]
    image = s.render(spp=1)
    want, hit, cos_view, cos_light, _ = reference_render(
        s, lookup=lambda x: ref.lookup_edits(x, dicts, *ref.sphere_surface()))
    unedited = reference_render(s)[0]
    inner = hit & (cos_view > 0.2) & (np.abs(cos_light) > 0.05)
    assert np.abs(want - unedited)[inner].max() > 0.1
    assert np.abs(image[..., 0] - want)[inner].max() < 2e-3


# ------------------------------------------------------------ compact support
@pytest.mark.parametrize("kind", KINDS)
def test_nothing_changes_beyond_the_radius_bit_for_bit(kind):
    rng = np.random.default_rng(11)
    radius = 0.6
    op = _operator(kind, _unit((-0.2, -1, 0.2)), rng, radius, "wendland")
    far = np.linalg.norm(UNIT - op.center, axis=1) > radius
    # Host, and per shading point in Dr.Jit.
    got = Edits([op]).lookup(UNIT)
    assert np.array_equal(got[far], UNIT[far]) and not np.array_equal(got[~far], UNIT[~far])
    x32 = np.float32(UNIT)
    got32 = np.array(lookup_dr([op], "sequential", mi.Point3f(*x32.T), se.Sphere())).T
    assert np.array_equal(got32[far], x32[far])


def test_beyond_the_radius_the_rendered_sphere_is_unchanged_bit_for_bit():
    s = se.Session(SPHERE_XML, width=64, height=64)
    before = s.render(spp=1, seed=3)
    p, hit = positions(s, seed=3)
    m = s.editable()
    own = [np.array(s.params[k]) for k in (m.key_position, m.key_normal)]
    faces, rest = m.faces, m.rest
    edge = max(np.linalg.norm(rest[faces[:, i]] - rest[faces[:, (i + 1) % 3]], axis=1).max()
               for i in range(3))
    radius, c = 0.5, tuple(_unit((-0.2, -0.95, 0.2)))
    for op in (Scale(c, 1.8, radius), Rotate(c, 90, radius), Split(c, (1, 0, 0), 0.3, radius),
               Square(c, (1, 0, 0), radius)):
        s.edit(op)
        after = s.render(spp=1, seed=3)
        far_v = np.linalg.norm(rest - op.center, axis=1) > radius
        for key, values in zip((m.key_position, m.key_normal), own, strict=True):
            looked = np.array(s.params[key]).reshape(-1, 3)
            assert np.array_equal(looked[far_v], values.reshape(-1, 3)[far_v]), op.type
        far = np.linalg.norm(p - op.center, axis=-1) > radius + edge
        assert far[hit].sum() > 500
        assert np.array_equal(after[far], before[far]), op.type
        assert np.abs(after - before).max() > 0.02, op.type
        s.undo()
    assert np.array_equal(s.render(spp=1, seed=3), before)


# ------------------------------------------------------- files, undo and redo
def test_edit_files_round_trip_every_kind(tmp_path):
    s = se.Session(SPHERE_XML, width=48, height=48)
    c = tuple(_unit((-0.2, -0.95, 0.2)))
    s.drag(c, tuple(_unit((0.0, -1.0, 0.0))), radius=0.6)
    s.edit(Scale(c, 1.5, 0.8))
    s.edit({"type": "rotate", "shape": "sphere", "center": list(c), "angle": 45.0,
            "radius": 0.8, "distance": "geodesic"})
    s.edit(Split(c, (1, 0, 0), 0.3, 0.8, kernel="inverse"))
    s.edit(Square(c, (1, 0, 0), 0.8, strength=0.5))
    image = s.render(spp=1)
    s.save_edits(tmp_path / "ops.json")
    text = json.loads((tmp_path / "ops.json").read_text())
    assert [e["type"] for e in text["edits"]] == ["drag", *KINDS]
    assert text["edits"][1] == {"type": "scale", "shape": "sphere", "center": list(c),
                                "factor": 1.5, "radius": 0.8, "kernel": "wendland"}
    assert Edits.from_file(EditFile.load(tmp_path / "ops.json")).drags == s.edits.drags
    again = se.Session(SPHERE_XML, width=48, height=48)
    again.load_edits(tmp_path / "ops.json")
    assert again.edits.drags == s.edits.drags
    assert np.array_equal(again.render(spp=1), image)
    np.testing.assert_array_equal(se.load_edits(tmp_path / "ops.json").lookup(UNIT),
                                  s.edits.lookup(UNIT))


def test_undo_and_redo_walk_through_operators_and_drags():
    s = se.Session(SPHERE_XML, width=48, height=48)
    c = tuple(_unit((-0.2, -0.95, 0.2)))
    images = [s.render(spp=1)]
    made = []
    for make in (lambda: s.edit(Scale(c, 1.6, 0.8)),
                 lambda: s.drag(c, tuple(_unit((0.0, -1.0, 0.0))), radius=0.6),
                 lambda: s.edit(Rotate(c, 90, 0.8)),
                 lambda: s.edit(Split(c, (1, 0, 0), 0.3, 0.8)),
                 lambda: s.edit(Square(c, (0, 0, 1), 0.8))):
        made.append(make())
        images.append(s.render(spp=1))
    assert all(not np.array_equal(a, b) for a, b in zip(images, images[1:], strict=False))
    for i in reversed(range(len(made))):
        assert s.undo() == made[i]
        assert np.array_equal(s.render(spp=1), images[i])
    assert s.undo() is None
    for i, g in enumerate(made):
        assert s.redo() == g
        assert np.array_equal(s.render(spp=1), images[i + 1])


C0 = [0.0, -1.0, 0.0]


@pytest.mark.parametrize("record, message", [
    ({"type": "scale", "center": C0, "factor": 0, "radius": 1}, "scale factor must be between"),
    ({"type": "scale", "center": C0, "factor": 1.5}, "scale is missing 'radius'"),
    ({"type": "scale", "center": C0, "factor": 1.5, "radius": 1, "axis": 1},
     "unknown scale field"),
    ({"type": "rotate", "center": C0, "angle": "90", "radius": 1}, "rotate angle"),
    ({"type": "rotate", "center": C0, "angle": 400, "radius": 1}, "between -360 and 360"),
    ({"type": "split", "center": C0, "direction": [0, 0, 0], "separation": 0.2, "radius": 1},
     "split direction must not be zero"),
    ({"type": "split", "center": C0, "direction": [0, 2, 0], "separation": 0.2, "radius": 1},
     "along the surface normal at the center"),
    ({"type": "square", "center": C0, "direction": [1, 0, 0], "radius": 1, "strength": 2},
     "square strength must be between 0 and 1"),
    ({"type": "square", "center": [0, -3, 0], "direction": [1, 0, 0], "radius": 1},
     "square center .* is 2 off the surface"),
    ({"type": "scale", "center": C0, "factor": 2, "radius": -1}, "scale radius must be > 0"),
])
def test_bad_operator_records_are_one_line_errors(tmp_path, record, message):
    s = se.Session(SPHERE_XML, width=16, height=16)
    with pytest.raises(se.ShadeEditError, match=message) as err:
        s.edit(record)
    assert "\n" not in str(err.value) and s.edit_count == 0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"version": 2, "edits": [{**record, "shape": "sphere"}]}))
    with pytest.raises(se.ShadeEditError, match=f"bad.json: edit 1: .*{message}"):
        s.load_edits(path)
    assert s.edit_count == 0


# --------------------------------------------------- what the highlight shows
def _highlight(image, threshold=0.5):
    """Centroid, aspect, principal axis, area and bounding-box fill of the bright pixels."""
    ys, xs = np.nonzero(image[..., 0] > threshold)
    pts = np.stack([xs, ys], 1).astype(float)
    centroid = pts.mean(0)
    evals, evecs = np.linalg.eigh(np.cov((pts - centroid).T))
    box = (np.ptp(xs) + 1) * (np.ptp(ys) + 1)
    return centroid, np.sqrt(evals[1] / evals[0]), evecs[:, 1], len(pts), len(pts) / box


@pytest.fixture(scope="module")
def highlight_session():
    """kd = 0 isolates the highlight (the paper's Fig. 1); C is where it is brightest."""
    s = se.Session(SPHERE_XML, width=128, height=128, kd=0.0, ks=1.0)
    image = s.render(spp=16)
    c = s.pick(*_highlight(image)[0]).point
    return s, image, c


def test_scale_grows_the_highlight_area_by_the_factor_squared(highlight_session):
    s, image, c = highlight_session
    area = _highlight(image)[3]
    # A wide kernel: where the grown highlight reaches, w is still 0.96 (the area comes out
    # about 9% short of s^2 at this radius; 12.5% at r = 1.5).
    for factor, lo, hi in ((1.6, 0.85, 1.02), (1 / 1.6, 0.9, 1.1)):
        s.edit(Scale(c, factor, 2.0))
        grown = _highlight(s.render(spp=16))
        s.undo()
        assert lo < grown[3] / area / factor**2 < hi, (factor, grown[3] / area)
        assert np.linalg.norm(grown[0] - _highlight(image)[0]) < 1.0  # about C


def test_rotate_turns_a_dragged_ellipse_by_the_angle(highlight_session):
    s, image, _ = highlight_session
    centroid, _, _, area, _ = _highlight(image)
    r_px = np.sqrt(area / np.pi)
    diagonal = np.array([1.0, 1.0]) / np.sqrt(2)
    s.drag_pixels(tuple(centroid + r_px * diagonal), tuple(centroid + 3 * r_px * diagonal))
    try:
        c1, aspect1, axis1, _, _ = _highlight(s.render(spp=16))
        assert aspect1 > 1.5
        s.edit(Rotate(s.pick(*c1).point, 90, 2.0))  # about the ellipse's centre
        c2, aspect2, axis2, _, _ = _highlight(s.render(spp=16))
        turned = np.degrees(np.arccos(abs(axis1 @ axis2)))
        assert turned > 80, turned
        assert aspect2 > 0.8 * aspect1 and np.linalg.norm(c2 - c1) < 2.0
        # +45 degrees is counter-clockwise seen from the camera (outside the sphere): the
        # ellipse along the image's down-right diagonal (y down) becomes horizontal.
        s.undo()
        s.edit(Rotate(s.pick(*c1).point, 45, 2.0))
        assert abs(_highlight(s.render(spp=16))[2] @ (1, 0)) > 0.95
    finally:
        s.undo(), s.undo()


def test_split_makes_two_highlights_a_separation_apart(highlight_session):
    s, image, c = highlight_session
    area = _highlight(image)[3]
    s.edit(Split(c, (1, 0, 0), 0.4, 1.5))
    after = s.render(spp=16)
    s.undo()
    labels, count = ndimage.label(after[..., 0] > 0.5)
    sizes = np.bincount(labels.ravel())[1:]
    # On a mesh the triangles the dividing line crosses interpolate between the two
    # looked-up points, through C: a hairline one triangle wide (a few pixels here).
    big = np.flatnonzero(sizes > 0.25 * area) + 1
    assert len(big) == 2 and sizes.sum() - sizes[big - 1].sum() < 0.25 * area, sizes
    (_, x1), (_, x2) = ndimage.center_of_mass(np.ones_like(labels), labels, big)
    assert abs(x2 - x1) > 2 * np.sqrt(area / np.pi)  # farther apart than a diameter


def test_split_on_the_analytic_sphere_gives_exactly_two_highlights(tmp_path):
    xml = tmp_path / "ball.xml"
    xml.write_text(ANALYTIC_XML.read_text().replace(
        '<bsdf type="shadeedit"/>',
        '<bsdf type="shadeedit"><float name="kd" value="0"/><float name="ks" value="1"/></bsdf>'))
    s = se.Session(xml, width=96, height=96)
    image = s.render(spp=4)
    c = s.pick(*_highlight(image)[0]).point
    s.edit(Split(c, (1, 0, 0), 0.4, 1.5))
    assert ndimage.label(s.render(spp=4)[..., 0] > 0.5)[1] == 2


def test_square_fills_its_bounding_box(highlight_session):
    s, image, c = highlight_session
    fill = _highlight(image)[4]
    assert fill < 0.8  # a disc fills pi/4 of its box
    s.edit(Square(c, (1, 0, 0), 1.0))  # axes along the image's (x is the camera's right)
    square = _highlight(s.render(spp=16))
    s.undo()
    assert square[4] > 0.88 and square[4] > fill + 0.1, (fill, square[4])


def test_session_edit_takes_any_kind_and_refuses_other_things():
    s = se.Session(SPHERE_XML, width=16, height=16)
    drag = s.edit(se.Drag((0, -1, 0), tuple(_unit((0.1, -1, 0))), radius=0.5))
    assert isinstance(drag, se.Drag) and s.edit_count == 1
    with pytest.raises(se.ShadeEditError, match="an edit must be an edit record"):
        s.edit(42)
    snapped = s.edit(Scale((0, -1.02, 0), 1.5, 0.5))  # 2% off: snapped onto the surface
    assert np.allclose(snapped.center, (0, -1, 0), atol=1e-7) and s.edits.drags[-1] is snapped
    dr.eval()  # nothing pending
