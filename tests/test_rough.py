"""Meshes like users bring (coarse, irregular, creased, nearly touching) and Spot: edits that
stay on the surface, exact at every pixel, and the unedited look Mitsuba's (issue 12).

The reference (meshscene.reference) evaluates L exactly at each pixel's surface point and
shades it in numpy; the render only ever interpolates (vertex attributes, sample lattices).
128 x 128, 1 spp, box filter, a directional light.
"""

from __future__ import annotations

import meshscene as ms
import mitsuba as mi
import numpy as np
import pytest
import reference as ref
from conftest import ROOT
from scipy import ndimage

import mi_shadeedit as se
from mi_shadeedit.edits import Scale, Split
from mi_shadeedit.geometry.meshio import write_ply
from mi_shadeedit.geometry.rough import ROUGH
from mi_shadeedit.soundness import report

SIZE = 128
LIGHT = (1.0, 1.5, -1.0)
SPOT = ROOT / "scenes" / "meshes" / "spot.obj"
#: Camera and light per mesh: the object in view, a highlight on a broad part of it.
VIEWS = {
    "finger": dict(origin=(0.6, -4.2, 2.0), target=(0.45, 0, 0), fov=40),
    "bevelled_box": dict(origin=(2.5, -3.5, 2.5), fov=24, light=(-0.4, 1.0, -1.0)),
    "washer": dict(origin=(1.5, -3.5, 3.0), fov=36),
    "c_shape": dict(origin=(0.5, -2.5, 4.5), fov=34),
    "plate": dict(origin=(0.3, -2.0, 4.0), fov=36, light=(0.3, -2.0, -4.0)),
    "spot": dict(to_world='<rotate x="1" angle="90"/><rotate z="1" angle="150"/>'),
}
CASES = list(VIEWS)


def _scene(folder, case):
    view = dict(VIEWS[case])
    if case == "spot":
        return ms.write_scene(folder, SPOT, name="spot", size=SIZE, **view), LIGHT
    p, f, n = ROUGH[case]()
    write_ply(folder / f"{case}.ply", p, f, normals=n)
    light = view.pop("light", LIGHT)
    return ms.write_scene(folder, folder / f"{case}.ply", name=case, size=SIZE, light=light,
                          **view), light


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rough")
    return {case: _scene(folder, case) for case in CASES}


def _normals(session):
    """The reference's vertex normals: what Mitsuba shades the unedited mesh with."""
    m = session.editable()
    n = np.array(mi.traverse(m.shape)["vertex_normals"], np.float64).reshape(-1, 3)
    n = n @ m.to_world[:3, :3]
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _bright_pixel(session, light, avoid=None):
    """The brightest usable pixel of the unedited render (off silhouettes and shadows)."""
    want, ok = ms.reference(session, [], _normals(session), light)
    if avoid is not None:
        ok &= ~avoid
    return np.unravel_index(np.argmax(np.where(ok, want, -1)), want.shape)[::-1]


def _pixels_where(session, predicate):
    """Pixels (x, y) well inside the object whose surface point (object space) satisfies
    ``predicate`` (one vectorised test over all pixels)."""
    pw, _, hit = ms.pixel_points(session)
    m = session.editable()
    x = (pw - m.to_world[:3, 3]) @ np.linalg.inv(m.to_world[:3, :3]).T
    ys, xs = np.nonzero(ms.erode(ms.erode(hit)) & predicate(x))
    return list(zip(xs.tolist(), ys.tolist(), strict=True))


def _edits(session, light, kind):
    """The edit to check: one drag of 8-9 px from the highlight; a drag from the finger's
    highlight to the body; or three edits with an operator (default radii)."""
    x, y = _bright_pixel(session, light)
    if kind == "drag":
        session.drag_pixels((x, y), (x + 6, y + 6))
    elif kind == "feature":
        on_finger = _pixels_where(session, lambda p: p[..., 0] > 1.05)
        on_body = _pixels_where(session, lambda p: (p[..., 0] < 0.55) & (np.abs(p[..., 2]) < 0.3))
        image = ms.render(session)
        a = max(on_finger, key=lambda q: image[q[1], q[0]])
        b = min(on_body, key=lambda q: np.hypot(q[0] - a[0] + 10, q[1] - a[1]))
        session.drag_pixels(a, b)
    else:
        session.drag_pixels((x, y), (x + 6, y + 5))
        c = session.pick(x + 4, y + 3).point
        size = session.surface.size
        session.edit(Scale(c, 1.4, 0.25 * size))
        session.drag_pixels((x + 3, y - 2), (x - 3, y + 3))
    return session.edits.drags


EXACT = [(case, "drag") for case in CASES] + [("finger", "feature")] + [
    (case, "stack") for case in ("finger", "c_shape", "spot")]


@pytest.mark.parametrize("case, kind", EXACT)
def test_edited_renders_are_exact_at_every_pixel(scenes, case, kind):
    path, light = scenes[case]
    s = se.Session(path)
    normals = _normals(s)
    unedited, _ = ms.reference(s, [], normals, light)
    drags = _edits(s, light, kind)
    want, ok = ms.reference(s, drags, normals, light)
    got = ms.render(s)
    assert ok.sum() > 1000
    change = np.abs(want - unedited)[ok]
    assert change.max() > 0.005 and (change > 0.002).sum() > 20, case  # the edit shows
    err = np.abs(got - want)[ok]
    assert np.percentile(err, 99) <= 0.02 and err.max() <= 0.06, (
        np.percentile(err, 99), err.max())


# ------------------------------------------------------------ no fold, no tear
def _new_edges(image, reference, ok):
    """The largest jump between neighbouring usable pixels of ``image`` beyond the jump
    between the same two pixels of ``reference``."""
    out = 0.0
    for a, b in ((np.s_[1:, :], np.s_[:-1, :]), (np.s_[:, 1:], np.s_[:, :-1])):
        both = ok[a] & ok[b]
        if both.any():
            added = np.abs(image[a] - image[b]) - np.abs(reference[a] - reference[b])
            out = max(out, float(added[both].max()))
    return out


@pytest.mark.parametrize("case", ["finger", "bevelled_box", "washer", "c_shape", "spot"])
def test_default_radius_drags_fold_nothing_and_tear_nothing(scenes, case):
    path, light = scenes[case]
    s = se.Session(path)
    x, y = _bright_pixel(s, light)
    s.drag_pixels((x, y), (x + 6, y + 6))
    rep = report(s)
    assert rep.folded_triangles == 0, rep.summary()
    # A tear is a jump of the lookup: neighbouring pixels look up points far apart. The
    # render adds none either: its jumps between neighbouring pixels are the reference's.
    want, ok = ms.reference(s, s.edits.drags, _normals(s), light)
    assert _new_edges(ms.render(s), want, ok) < 0.02
    # And the lookup itself: neighbouring pixels look up neighbouring points.
    pw, _, hit = ms.pixel_points(s)
    m = s.editable()
    x = (pw.reshape(-1, 3) - m.to_world[:3, 3]) @ np.linalg.inv(m.to_world[:3, :3]).T
    looked = ms.lookup(s, s.edits.drags, x)[0].reshape(pw.shape)
    x = x.reshape(pw.shape)
    for axis in (0, 1):
        step = np.linalg.norm(np.diff(x, axis=axis), axis=-1)
        moved = np.linalg.norm(np.diff(looked, axis=axis), axis=-1)
        both = np.diff(hit.astype(int), axis=axis) == 0
        both &= hit[1:, :] if axis == 0 else hit[:, 1:]
        near = both & (step < 4 * np.median(step[both])) & (step > 0)  # not across an occlusion
        # Bounded (a tear is not): the lookup stretches at most ~1.7x in its chart, more where
        # the chart unfolds a crease.
        ratio = moved[near] / step[near]
        assert ratio.max() <= 6, ratio.max()


# ---------------------------------------------------------------------- a split
def test_a_split_on_a_mesh_gives_two_highlights_and_no_line(tmp_path):
    from mi_shadeedit.geometry.generate import lumpy_sphere

    p, f, n = lumpy_sphere(3)  # 642 vertices: the dividing line crosses big triangles
    write_ply(tmp_path / "lumpy.ply", p, f, normals=n)
    path = ms.write_scene(tmp_path, tmp_path / "lumpy.ply", name="lumpy", size=SIZE)
    text = path.read_text().replace('<float name="kd" value="0.6"/><float name="ks" value="0.4"/>',
                                    '<float name="kd" value="0"/><float name="ks" value="1"/>')
    path.write_text(text)
    s = se.Session(path)
    image = s.render(spp=4)[..., 0]
    bright = image > 0.5
    area = int(bright.sum())
    cy, cx = ndimage.center_of_mass(bright)
    c = s.pick(cx, cy).point
    s.edit(Split(c, (1, 0, 0), 0.5, 1.2))
    after = s.render(spp=4)[..., 0]
    labels, count = ndimage.label(after > 0.5)
    sizes = np.bincount(labels.ravel())[1:]
    assert count == 2 and sizes.min() > 0.3 * area, sizes
    # No line between them: along the row through the centre, the shading between the two
    # highlights stays below half of their peak.
    (_, x1), (_, x2) = ndimage.center_of_mass(after > 0.5, labels, [1, 2])
    lo, hi = sorted((int(x1), int(x2)))
    row = after[int(round(cy)), lo:hi]
    assert row.min() < 0.5 and (row[len(row) // 3:2 * len(row) // 3] < 0.5).all(), row


# ------------------------------------------------------- the unedited look is Mitsuba's
def _diffuse_scene(path):
    text = path.read_text()
    start = text.index('<bsdf type="shadeedit">')
    end = text.index("</bsdf>", start) + len("</bsdf>")
    return text[:start] + ('<bsdf type="diffuse"><rgb name="reflectance" value="0.6"/></bsdf>'
                           ) + text[end:]


@pytest.mark.parametrize("case, file_normals", [
    ("finger", False), ("c_shape", True), ("bevelled_box", True), ("washer", True),
    ("lumpy", True), ("lumpy", False)])
def test_unedited_shadeedit_is_mitsubas_diffuse(tmp_path, case, file_normals):
    from mi_shadeedit.geometry.generate import lumpy_sphere

    if case == "lumpy":
        p, f, n = lumpy_sphere(3)
    else:
        p, f, n = ROUGH[case]()
    write_ply(tmp_path / "m.ply", p, f, normals=n if file_normals else None)
    view = {k: v for k, v in VIEWS.get(case, {}).items() if k != "light"}
    path = ms.write_scene(tmp_path, tmp_path / "m.ply", name="m", size=96, **view)
    path.write_text(path.read_text().replace(
        '<float name="ks" value="0.4"/>',
        '<float name="ks" value="0"/><string name="normalization" value="energy"/>'))
    s = se.Session(path)
    s.drag(*s.editable().rest[[0, 1]])  # an edit elsewhere (then taken back) changes nothing
    s.undo()
    got = s.render(spp=1)
    other = tmp_path / "diffuse.xml"
    other.write_text(_diffuse_scene(path))
    want = np.array(mi.render(se.load_file(other), spp=1))
    assert np.abs(got - want).max() <= 1e-5


# ---------------------------------------------------------------- picking
def test_a_drag_that_ends_off_the_silhouette_ends_on_it(scenes):
    path, light = scenes["bevelled_box"]
    s = se.Session(path)
    _, _, hit = ms.pixel_points(s)
    ys, xs = np.nonzero(hit)
    y = int(np.median(ys))
    row = np.flatnonzero(hit[y])
    right = int(row.max())  # the silhouette on this row
    a = s.pick(right - 6, y)
    b = s.pick(right + 9, y, nearest=True, shape=a.shape)
    # The drag goes to the silhouette (within a pixel on screen), not across the object.
    eye = np.array(s.sensor.world_transform().matrix, np.float64).reshape(4, 4)
    to_camera = np.linalg.inv(eye)
    m = s.editable()
    fov = float(np.array(mi.traverse(s.sensor)["x_fov"]).ravel()[0])

    def screen_x(point):
        world = np.append(np.asarray(point) @ m.to_world[:3, :3].T + m.to_world[:3, 3], 1)
        cam = to_camera @ world
        return (0.5 - cam[0] / cam[2] / (2 * np.tan(np.radians(fov) / 2))) * SIZE

    px = screen_x(b.point)
    assert right - 1 <= px - 0.5 <= right + 1.5, (px, right)
    # Without naming the shape, the nearest of the editable ones: the same point (it used
    # to be None: ``nearest`` did nothing without ``shape``), and far off the image too.
    assert s.pick(right + 9, y, nearest=True) == b
    far = s.pick(8 * SIZE, y, nearest=True)
    assert far is not None and far.shape == a.shape and screen_x(far.point) - 0.5 >= right - 1
    s.drag_pixels((right - 6, y), (right + 9, y))
    assert np.allclose(s.edits.drags[-1].target, b.point)
    # A pointer far past the image's edge goes to the silhouette too (it used to be "shows
    # nowhere in the image": the search stopped before its window reached the image).
    s.drag_pixels((right - 6, y), (8 * SIZE, y))
    assert screen_x(s.edits.drags[-1].target) - 0.5 >= right - 1


# --------------------------------------------------------------- bad mesh files
def _ply(path, positions, faces, fmt="binary_little_endian"):
    header = ["ply", f"format {fmt} 1.0", f"element vertex {len(positions)}",
              "property float x", "property float y", "property float z",
              f"element face {len(faces)}", "property list uchar int vertex_indices",
              "end_header"]
    if fmt == "ascii":
        body = "\n".join(" ".join(map(str, p)) for p in positions)
        body += "\n" + "\n".join("3 " + " ".join(map(str, f)) for f in faces) + "\n"
        path.write_text("\n".join(header) + "\n" + body)
        return
    rec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"], rec["i"] = 3, faces
    path.write_bytes(("\n".join(header) + "\n").encode() + np.asarray(
        positions, "<f4").tobytes() + rec.tobytes())


def _obj(path, positions, faces):
    lines = [f"v {x} {y} {z}" for x, y, z in positions]
    lines += ["f " + " ".join(str(i) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")


TETRA = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
TETRA_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
BAD_FILES = {
    "ply index = vertex count": ("ply", TETRA, np.array([[0, 1, 4]]), "face 0 refers to vertex 4"),
    "ply index 1e6": ("ply", TETRA, np.array([[0, 1, 10**6]]), "vertex 1000000"),
    "ply index 2^31-1": ("ply", TETRA, np.array([[0, 1, 2**31 - 1]]), "vertex 2147483647"),
    "ply negative index": ("ply", TETRA, np.array([[0, -1, 2]]), "vertex -1"),
    "ascii ply index out of range": ("ascii", TETRA, np.array([[0, 1, 7]]), "vertex 7"),
    "ply vertices only": ("ply", TETRA, np.zeros((0, 3), int), "no faces"),
    "obj index out of range": ("obj", TETRA, np.array([[1, 2, 9]]), "refers to vertex 9"),
    "obj index 0": ("obj", TETRA, np.array([[0, 1, 2]]),
                    "refers to vertex 0 but only 4 are defined before it (OBJ counts from 1"),
    "obj relative index out of range": ("obj", TETRA, np.array([[-1, -2, -9]]),
                                        "refers to vertex -9"),
    "obj vertices only": ("obj", TETRA, np.zeros((0, 3), int), "no faces"),
    "empty obj": ("obj", np.zeros((0, 3)), np.zeros((0, 3), int), "no vertices"),
}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_a_bad_mesh_file_is_one_line_naming_it(tmp_path, name):
    kind, positions, faces, message = BAD_FILES[name]
    suffix = "obj" if kind == "obj" else "ply"
    mesh = tmp_path / f"bad.{suffix}"
    if kind == "obj":
        _obj(mesh, positions, faces)
    else:
        _ply(mesh, positions, faces, "ascii" if kind == "ascii" else "binary_little_endian")
    path = ms.write_scene(tmp_path, mesh, name="bad", size=16)
    with pytest.raises(se.ShadeEditError) as e:
        se.Session(path)
    text = str(e.value)
    assert "\n" not in text and "bad." in text and message in text, text


def test_relative_obj_indices_load_as_the_absolute_ones(tmp_path):
    absolute, relative = tmp_path / "abs.obj", tmp_path / "rel.obj"
    _obj(absolute, TETRA, TETRA_F + 1)
    _obj(relative, TETRA, TETRA_F - 4)  # -4 .. -1: the four vertices counted back
    images = []
    for mesh in (absolute, relative):
        s = se.Session(ms.write_scene(tmp_path, mesh, name=mesh.stem, size=32,
                                      origin=(2, -3, 2), target=(0.3, 0.3, 0.3)))
        images.append(s.render(spp=1))
    assert images[0].max() > 0.1 and np.array_equal(images[0], images[1])


@pytest.mark.parametrize("scale", [1e-12, 1e-9, 1e11, 1e15])
def test_any_size_projects_exactly_or_refuses_in_one_line(tmp_path, scale):
    from mi_shadeedit.geometry.generate import lumpy_sphere

    p, f, n = lumpy_sphere(3)
    write_ply(tmp_path / "m.ply", p * scale, f, normals=n)
    path = ms.write_scene(tmp_path, tmp_path / "m.ply", name="m", size=48,
                          origin=tuple(np.array([0, -4.5, 1.0]) * scale), fov=32)
    s = se.Session(path)
    surface = s.surface
    rng = np.random.default_rng(0)
    V, F = ms.object_mesh(s)  # as Mitsuba loaded it (float32 in the file)
    q = V[rng.integers(0, len(V), 200)] * (1 + 0.02 * rng.normal(size=(200, 1)))
    got = surface.project(q).p
    want = ref.closest_on_mesh(q, V, F)[0]
    # Distances (where two triangles are nearly as close, either point is right).
    d_got, d_want = (np.linalg.norm(x - q, axis=1) for x in (got, want))
    assert np.abs(d_got - d_want).max() <= 1e-6 * scale * np.abs(p).max()
    assert np.abs(ref.closest_on_mesh(got, V, F)[0] - got).max() \
        <= 1e-9 * np.abs(V).max()  # and on the surface
    a, b = p[10] * scale, p[11] * scale
    s.drag(a, b)
    assert np.isfinite(s.render(spp=1)).all()
    with pytest.raises(se.ShadeEditError) as e:
        s.drag(a * 1.2, b)  # 20% of the size off the surface: refused, with the true distance
    assert f"{0.2 * np.linalg.norm(a):.2g}"[:3] in str(e.value) or "off the surface" in str(e.value)
    with pytest.raises(se.ShadeEditError, match="too far"):
        s.edits.lookup([[1e300, 0.0, 0.0]], surface)
