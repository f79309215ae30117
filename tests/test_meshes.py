"""Edits on arbitrary meshes against a per-pixel reference (see meshscene.py).

The render interpolates the looked-up normal and position across each triangle from its
corners, or from the triangle's sample lattice where that is not exact; the reference
evaluates L(X) exactly at every pixel. Measured at 96 x 96 after one drag: max 1e-3 to 8e-3
(Spot, the torus, the lumpy sphere), whatever the mesh's resolution.
"""

from __future__ import annotations

import json

import meshscene as ms
import numpy as np
import pytest
import reference as ref
from conftest import ROOT

import mi_shadeedit as se
from mi_shadeedit.geometry.generate import lumpy_sphere
from mi_shadeedit.geometry.meshio import write_ply

LIGHT = (1.0, 1.5, -1.0)
SPOT = ROOT / "scenes" / "meshes" / "spot.obj"
TORUS = ROOT / "scenes" / "meshes" / "torus.ply"
SPOT_TO_WORLD = '<rotate x="1" angle="90"/><rotate z="1" angle="150"/>'


def _lumpy(tmp_path, subdivisions=4):
    p, f, n = lumpy_sphere(subdivisions)
    path = tmp_path / "lumpy.ply"
    write_ply(path, p, f, normals=n)  # no UVs
    return path


def _session(tmp_path, case, size=96):
    if case == "spot":
        path = ms.write_scene(tmp_path, SPOT, name="spot", to_world=SPOT_TO_WORLD, size=size)
    elif case == "torus":
        path = ms.write_scene(tmp_path, TORUS, name="torus", size=size,
                              to_world='<rotate x="1" angle="60"/>')
    else:
        path = ms.write_scene(tmp_path, _lumpy(tmp_path), name="lumpy", size=size)
    s = se.Session(path)
    # The reference's vertex normals: Mitsuba's own (spot's file has none: Mitsuba's
    # computed ones, the copies at its UV seams sharing one); the PLYs carry theirs.
    return s, _file_normals(s)


def _file_normals(session):
    import mitsuba as mi

    # Mitsuba holds them in world space: back to the file's with the transpose of to_world.
    n = np.array(mi.traverse(session.editable().shape)["vertex_normals"]).reshape(-1, 3)
    n = n @ session.editable().to_world[:3, :3]
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _drag_on_screen(session, radius, offset=(9, -11)):
    """A drag between two pixels near the middle of the object (A up-right of B)."""
    _, _, hit = ms.pixel_points(session)
    ys, xs = np.nonzero(hit)
    order = np.argsort(np.hypot(ys - ys.mean(), xs - xs.mean()))
    b = next(p for i in order if (p := session.pick(xs[i], ys[i])) is not None)
    bx, by = xs[order[0]], ys[order[0]]
    a = session.pick(bx + offset[0], by + offset[1], nearest=True, shape=b.shape)
    return session.drag(a.point, b.point, shape=b.shape, radius=radius)


#: (max, mean) per-pixel error of one edit at 96 x 96, off silhouettes and shadows.
BOUNDS = {"spot": (0.02, 5e-4), "torus": (0.02, 5e-4), "lumpy": (0.02, 5e-4)}


@pytest.mark.parametrize("case", ["spot", "torus", "lumpy"])
def test_unedited_mesh_matches_its_own_normals(tmp_path, case):
    s, normals = _session(tmp_path, case)
    want, ok = ms.reference(s, [], normals, LIGHT)
    got = ms.render(s)
    assert ok.sum() > 500
    assert np.abs(got - want)[ok].max() < 1e-4


@pytest.mark.parametrize("case", ["spot", "torus", "lumpy"])
def test_edited_mesh_matches_the_reference(tmp_path, case):
    s, normals = _session(tmp_path, case)
    unedited, _ = ms.reference(s, [], normals, LIGHT)
    _drag_on_screen(s, radius=(0.4 if case == "torus" else 0.3) * s.surface.size,
                    offset=(12, -14) if case == "torus" else (9, -11))
    want, ok = ms.reference(s, s.edits.drags, normals, LIGHT)
    got = ms.render(s)
    assert np.abs(want - unedited)[ok].max() > 0.05  # the edit shows in this view
    err = np.abs(got - want)[ok]
    assert ok.sum() > 500
    hi, mean = BOUNDS[case]
    assert err.max() < hi and err.mean() < mean, (err.max(), err.mean())


def test_coarse_and_fine_meshes_are_alike_exact(tmp_path):
    # The lookup is sampled as finely as it needs on each triangle: a coarse mesh renders
    # an edit as exactly as a fine one.
    errors = []
    for sub in (2, 5):
        path = ms.write_scene(tmp_path, _lumpy(tmp_path, sub), name=f"l{sub}", size=96)
        s = se.Session(path)
        s.drag((-0.25, -0.95, 0.25), (0.0, -1.0, 0.05), radius=0.5)
        want, ok = ms.reference(s, s.edits.drags, s.editable().rest_normals, LIGHT)
        errors.append(np.abs(ms.render(s) - want)[ok].max())
    assert max(errors) < 0.02, errors


# ------------------------------------------------------------------ seams and charts
def _seam_vertices(session):
    """Positions that Mitsuba split into several vertices (UV seams between charts)."""
    rest = session.editable().rest
    _, first, counts = np.unique(rest, axis=0, return_index=True, return_counts=True)
    return rest[first[counts > 1]]


@pytest.mark.parametrize("which", [0, -1])
def test_drag_across_a_uv_seam_of_spot(tmp_path, which):
    probe = se.Session(ms.write_scene(tmp_path, SPOT, name="probe"))
    seams = _seam_vertices(probe)
    assert len(seams) > 200  # spot: 2,930 positions, 3,225 vertices once split at UV seams
    # Two places on different seams (the first and last in x order: different charts).
    order = np.argsort(seams[:, 0])
    b = seams[order[which]]
    normals_ref = _file_normals(probe)
    n = normals_ref[np.flatnonzero((probe.editable().rest == b).all(axis=1))[0]]
    # Look at the seam point straight on, lit from the camera's side: no to_world here.
    eye = b + 2.5 * n
    path = ms.write_scene(tmp_path, SPOT, name="seam", origin=tuple(eye), target=tuple(b),
                          fov=40, light=tuple(-n + 0.3 * np.cross(n, (0, 0, 1))), size=96)
    s = se.Session(path)
    a = s.surface.project_np((b + 0.08 * np.cross(n, (0.3, 0.2, 1.0)))[None])[0]
    s.drag(a, b, radius=0.25)
    # Every copy of a seam vertex got the same lookup: no crack in the attributes.
    m = s.editable()
    for key in (m.key_normal, m.key_position):
        values = np.array(s.params[key]).reshape(-1, 3)
        _, weld = np.unique(m.rest, axis=0, return_inverse=True)
        spread = np.zeros(weld.max() + 1)
        np.maximum.at(spread, weld.ravel(), np.abs(values - values[
            np.unique(weld.ravel(), return_index=True)[1][weld.ravel()]]).max(axis=1))
        assert spread.max() == 0
    light = tuple(-n + 0.3 * np.cross(n, (0, 0, 1)))
    normals_ref = _file_normals(s)
    want, ok = ms.reference(s, s.edits.drags, normals_ref, light)
    unedited, _ = ms.reference(s, [], normals_ref, light)
    err = np.abs(ms.render(s) - want)[ok]
    assert np.abs(want - unedited)[ok].max() > 0.05
    assert ok.sum() > 2000
    # A line along the seam would be a thin set of large errors: none is there.
    assert err.max() < 0.02 and err.mean() < 5e-4, (err.max(), err.mean())


# ------------------------------------------------------------------ several objects
PAIR = ROOT / "scenes" / "knot_torus.xml"


def _attributes(session, shape):
    m = session.editable(shape)
    return {k: np.array(session.params[k]).copy() for k in (m.key_normal, m.key_position)}


def _pixel_on(session, shape):
    """A pixel well inside ``shape`` (its 5x5 neighbourhood all on it)."""
    w, h = session.resolution
    for y in range(4, h - 4, 3):
        for x in range(4, w - 4, 3):
            if all((p := session.pick(x + dx, y + dy)) is not None and p.shape == shape
                   for dx in (-2, 2) for dy in (-2, 2)):
                return (x, y)
    raise AssertionError(f"{shape} is not in view")


def test_two_objects_with_one_shared_material_edit_independently(tmp_path):
    s = se.Session(PAIR, width=96, height=64, spp=1)
    assert list(s.shapes) == ["knot", "torus"]
    assert s.editable("knot").shape.bsdf() is s.editable("torus").shape.bsdf()  # one <ref>
    base = {k: _attributes(s, k) for k in s.shapes}
    on_torus, on_knot = _pixel_on(s, "torus"), _pixel_on(s, "knot")
    s.drag_pixels(on_torus, (on_torus[0] - 6, on_torus[1] + 8))
    now = {k: _attributes(s, k) for k in s.shapes}
    assert all(np.array_equal(now["knot"][k], base["knot"][k]) for k in now["knot"])
    assert not all(np.array_equal(now["torus"][k], base["torus"][k]) for k in now["torus"])
    s.drag_pixels(on_knot, (on_knot[0] + 6, on_knot[1] - 4))
    assert s.edit_count == 2 and len(s.editable("knot").edits) == 1
    # Round trip with shape ids: another session shows the same.
    path = tmp_path / "pair.json"
    s.save_edits(path)
    data = json.loads(path.read_text())
    assert data["version"] == 2 and [e["shape"] for e in data["edits"]] == ["torus", "knot"]
    t = se.Session(PAIR, width=96, height=64, spp=1)
    t.load_edits(path)
    for k in s.shapes:
        for key, values in _attributes(s, k).items():
            np.testing.assert_array_equal(_attributes(t, k)[key], values)
    # Undo walks back in the order the edits were made, across shapes.
    assert s.undo() is not None and len(s.editable("knot").edits) == 0
    assert len(s.editable("torus").edits) == 1


def test_version_1_edit_files_still_load(tmp_path):
    v1 = ROOT / "scenes" / "fig1_edits.json"
    assert json.loads(v1.read_text())["version"] == 1
    s = se.Session(ROOT / "scenes" / "sphere.xml", width=32, height=32)
    s.load_edits(v1)
    assert s.edit_count == 1
    # With several editable shapes, a version 1 file must say which one it edits.
    pair = se.Session(PAIR, width=32, height=32)
    edits = tmp_path / "v1.json"
    edits.write_text(json.dumps({"version": 1, "edits": []}))
    with pytest.raises(se.ShadeEditError, match="version 1 .* several editable shapes"):
        pair.load_edits(edits)
    se.Session(PAIR, width=32, height=32, shape="torus").load_edits(edits)


def test_an_edit_naming_a_missing_shape_is_one_line(tmp_path):
    path = tmp_path / "e.json"
    path.write_text(json.dumps({"version": 2, "edits": [
        {"type": "drag", "shape": "teapot", "source": [0, 0, 1], "target": [0, 0.1, 0.99]}]}))
    s = se.Session(PAIR, width=32, height=32)
    with pytest.raises(se.ShadeEditError) as e:
        s.load_edits(path)
    assert "teapot" in str(e.value) and "knot, torus" in str(e.value)
    assert "\n" not in str(e.value)


# ------------------------------------------------------------------ the paper's view
#: B shows A to within this fraction (what is left: the lattice's tolerance at B).
B_SHOWS_A = {"sphere": 0.005, "lumpy": 0.005, "spot": 0.005}


@pytest.mark.parametrize("scene", list(B_SHOWS_A))
def test_b_shows_what_a_showed_from_the_same_camera(tmp_path, scene):
    if scene == "sphere":
        s = se.Session(ROOT / "scenes" / "sphere.xml", width=128, height=128)
    elif scene == "lumpy":
        s = se.Session(ms.write_scene(tmp_path, _lumpy(tmp_path, 5), name="lumpy", size=128))
    else:
        s = se.Session(ms.write_scene(tmp_path, SPOT, name="spot", to_world=SPOT_TO_WORLD,
                                      size=128))
    # Rays through pixel centres (stratified, no jitter, 1 spp), for rendering and picking
    # alike: a pixel then shows exactly the shading at the point picked under it.
    sensor = _centre_sensor(s)
    before = s.render(sensor=sensor)
    # Pairs of lit pixels 14 px apart whose shading differs: drag the first onto the second.
    lit = before[..., 0] > 0.1
    pairs = [((x, y), (x + 10, y + 10)) for y in range(20, 100, 7) for x in range(20, 100, 7)
             if lit[y - 3:y + 4, x - 3:x + 4].all() and lit[y + 7:y + 14, x + 7:x + 14].all()
             and abs(before[y, x, 0] - before[y + 10, x + 10, 0]) > 0.05 * before[y, x, 0]]
    assert len(pairs) >= 2
    for (ax, ay), (bx, by) in (pairs[0], pairs[-1]):
        s.drag_pixels((ax, ay), (bx, by), sensor=sensor)
        after = s.render(sensor=sensor)
        want, got = before[ay, ax, 0], after[by, bx, 0]
        assert abs(got - want) <= B_SHOWS_A[scene] * want, (scene, (ax, ay), (bx, by), want, got)
        s.undo()


def _centre_sensor(session):
    import mitsuba as mi

    params = mi.traverse(session.sensor)
    w, h = session.resolution
    return se.load_dict({
        "type": "perspective", "fov_axis": "x", "fov": float(params["x_fov"][0]),
        "to_world": mi.ScalarTransform4f(
            np.array(session.sensor.world_transform().matrix).reshape(4, 4)),
        "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"}},
        "sampler": {"type": "stratified", "jitter": False, "sample_count": 1},
    })


def test_the_true_view_convention_is_an_option(tmp_path):
    path = ms.write_scene(tmp_path, _lumpy(tmp_path), name="lumpy")
    text = path.read_text().replace('<bsdf type="shadeedit">',
                                    '<bsdf type="shadeedit"><string name="view" value="true"/>')
    path.write_text(text)
    s = se.Session(path)
    s.drag((-0.25, -0.95, 0.25), (0.0, -1.0, 0.05), radius=0.5)
    normals = s.editable().rest_normals
    got = ms.render(s)
    for view, close in (("true", True), ("lookup", False)):
        want, ok = ms.reference(s, s.edits.drags, normals, LIGHT, view=view)
        assert (np.abs(got - want)[ok].max() < 0.02) == close, view


# ------------------------------------------------------------------ Mitsuba's sphere
def test_analytic_sphere_is_edited_exactly_per_pixel():
    import mitsuba as mi
    from conftest import reference_render

    scene = ROOT / "tests" / "data" / "analytic_sphere.xml"
    s = se.Session(scene, width=96, height=96)
    assert list(s.shapes) == ["ball"]
    drags = [s.drag((-0.18, -0.967, 0.18), (0.051, -0.997, -0.051), radius=0.8),
             s.drag((0.5, -0.8, -0.3), (0.35, -0.9, -0.2), radius=0.5, kernel="inverse")]
    image = s.render(spp=1)
    dicts = [g.to_dict() for g in drags]
    want, hit, cos_view, cos_light, _ = reference_render(
        s, lookup=lambda x: ref.lookup_sequential(x, dicts))
    unedited = reference_render(s)[0]
    inner = hit & (cos_view > 0.2) & (np.abs(cos_light) > 0.05)
    assert np.abs(want - unedited)[inner].max() > 0.1
    # No interpolation at all: float32 rounding only.
    assert np.abs(image[..., 0] - want)[inner].max() < 2e-3
    assert isinstance(s.editable().shape, mi.Shape) and not s.editable().shape.is_mesh()


# ------------------------------------------------------------------ bad meshes
def _bad_mesh_scene(tmp_path, kind):
    p, f, n = lumpy_sphere(2)
    if kind == "degenerate":
        f = np.concatenate([f, [[0, 0, 1], [2, 2, 2]]])  # zero-area triangles
    elif kind == "non-manifold":
        f = np.concatenate([f, [[f[0, 0], f[0, 1], f[5, 2]]]])  # a third face on one edge
    elif kind == "nan":
        p = p.copy()
        p[3] = np.nan
    write_ply(tmp_path / f"{kind}.ply", p, f, normals=n)
    return ms.write_scene(tmp_path, tmp_path / f"{kind}.ply", name=kind, size=32)


@pytest.mark.parametrize("kind", ["degenerate", "non-manifold", "nan"])
def test_bad_meshes_render_cleanly_or_fail_in_one_line(tmp_path, kind):
    try:
        s = se.Session(_bad_mesh_scene(tmp_path, kind))
        image = s.render(spp=1)
        assert np.isfinite(image).all()
        s.drag((-0.25, -0.95, 0.25), (0.0, -1.0, 0.05), radius=0.5)
        assert np.isfinite(s.render(spp=1)).all()
        assert kind != "nan"
    except se.ShadeEditError as e:
        assert "\n" not in str(e) and kind == "nan", str(e)


def test_an_empty_mesh_is_one_line(tmp_path):
    write_ply(tmp_path / "empty.ply", np.zeros((0, 3)), np.zeros((0, 3), int))
    with pytest.raises(se.ShadeEditError) as e:
        se.Session(ms.write_scene(tmp_path, tmp_path / "empty.ply", name="empty", size=16))
    assert "\n" not in str(e.value)


def test_a_non_mesh_shape_renders_and_refuses_edits_in_one_line(tmp_path):
    path = tmp_path / "rect.xml"
    path.write_text((ROOT / "tests" / "data" / "analytic_sphere.xml").read_text().replace(
        '<shape type="sphere" id="ball">', '<shape type="rectangle" id="card">'))
    s = se.Session(path, width=32, height=32)
    assert np.isfinite(s.render(spp=1)).all() and not s.shapes
    with pytest.raises(se.ShadeEditError, match="'card' is a 'rectangle'"):
        s.drag((0, 0, 0), (0.1, 0, 0), shape="card")
