"""``shadeedit new MESH -o scene.xml``: a ready scene for one's own mesh (issue 13, task 5).

Meshes are generated in code and written as PLY or OBJ; the scene ``new`` writes is rendered
small and must show the whole object (no object pixel on the image border, a reasonable part
of the image covered), lit (clearly brighter than black, with a highlight), also for a mesh far
from the origin and a hundred times smaller than the bundled ones.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import ROOT, positions

import mi_shadeedit as se
from mi_shadeedit.cli import main
from mi_shadeedit.geometry.generate import lumpy_sphere, torus, write_obj
from mi_shadeedit.geometry.meshio import write_ply

RES = ["--resolution", "64x48"]


def _run(argv, capsys) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's errors
        code = e.code
    out = capsys.readouterr()
    return code, out.out, out.err


def _new(capsys, mesh, scene, *extra) -> str:
    code, out, err = _run(["new", str(mesh), "-o", str(scene), *RES, *extra], capsys)
    assert code == 0, err
    assert err == ""
    return out


def check_framed_and_lit(scene, spp: int = 4) -> dict:
    """Render ``scene`` at its own size; the object in full view and lit. Returns figures."""
    s = se.Session(scene)
    image = s.render(spp=spp).mean(axis=-1)
    _, hit = positions(s)  # the object's pixels, from the camera rays' hits
    h, w = hit.shape
    assert (w, h) == s.resolution
    border = np.concatenate([hit[0], hit[-1], hit[:, 0], hit[:, -1]])
    assert not border.any(), "the object touches the image border"
    coverage = hit.mean()
    assert 0.10 <= coverage <= 0.70, coverage
    lit = image[hit]
    median, top = float(np.median(lit)), float(np.percentile(lit, 99))
    assert median > 0.1, median  # clearly brighter than black
    assert top > 1.5 * median, (top, median)  # a highlight
    near = hit.copy()  # the object and the pixels beside it (a 4-spp silhouette is soft)
    for axis in (0, 1):
        for step in (-1, 1):
            near |= np.roll(hit, step, axis=axis)
    assert (image[~near] == 0).all()  # the ambient light lights, and is not seen
    return {"coverage": coverage, "median": median, "top": top}


def test_a_ply_mesh(tmp_path, capsys):
    p, f, _ = torus()
    write_ply(tmp_path / "ring.ply", p, f)
    out = _new(capsys, tmp_path / "ring.ply", tmp_path / "ring.xml")
    assert f"wrote {tmp_path / 'ring.xml'}" in out
    assert f"shadeedit render {tmp_path / 'ring.xml'} -o out.png" in out
    text = (tmp_path / "ring.xml").read_text()
    assert '<string name="filename" value="ring.ply"/>' in text  # beside the scene
    assert '<shape type="ply" id="ring">' in text
    for name, value in (("width", "64"), ("height", "48"), ("spp", "16")):
        assert f'<default name="{name}" value="{value}"/>' in text
    check_framed_and_lit(tmp_path / "ring.xml")


def test_an_off_centre_small_obj_mesh(tmp_path, capsys):
    p, f, _ = lumpy_sphere(3)
    write_obj(tmp_path / "pebble.obj", p * 0.01 + (100.0, 0.0, 0.0), f)
    _new(capsys, tmp_path / "pebble.obj", tmp_path / "pebble.xml")
    check_framed_and_lit(tmp_path / "pebble.xml")
    # The camera orbits the mesh, not the origin: another view is framed as well.
    s = se.Session(tmp_path / "pebble.xml", azimuth=-120, elevation=50)
    _, hit = positions(s)
    assert hit.any() and not np.concatenate([hit[0], hit[-1], hit[:, 0], hit[:, -1]]).any()


def test_a_y_up_mesh_elsewhere(tmp_path, capsys):
    """Spot is y-up in its file; the scene names it relative to its own folder."""
    spot = ROOT / "scenes" / "meshes" / "spot.obj"
    (tmp_path / "scenes").mkdir()
    scene = tmp_path / "scenes" / "spot.xml"
    _new(capsys, spot, scene, "--up", "y")
    text = scene.read_text()
    (name,) = re.findall(r'name="filename" value="([^"]+)"', text)
    assert not name.startswith("/") and (scene.parent / name).resolve() == spot.resolve()
    assert 'up="0, 1, 0"' in text
    check_framed_and_lit(scene)


def test_a_scene_takes_edits(tmp_path, capsys):
    p, f, _ = lumpy_sphere(3)
    write_obj(tmp_path / "blob.obj", p, f)
    _new(capsys, tmp_path / "blob.obj", tmp_path / "blob.xml")
    s = se.Session(tmp_path / "blob.xml")
    assert list(s.shapes) == ["blob"]
    before = s.render(spp=4)
    s.drag_pixels((30, 20), (26, 26))
    assert np.abs(s.render(spp=4) - before).max() > 0.05
    out = tmp_path / "blob.png"
    code, printed, err = _run(["render", str(tmp_path / "blob.xml"), "--spp", "2",
                               "-o", str(out)], capsys)
    assert code == 0 and out.is_file(), err


def test_its_material_takes_a_grey_or_a_colour(tmp_path, capsys):
    # -D kd=0.6 is the default's grey to the bit; kd and ks as colours tint what each lights.
    p, f, _ = lumpy_sphere(3)
    write_obj(tmp_path / "blob.obj", p, f)
    scene = tmp_path / "blob.xml"
    _new(capsys, tmp_path / "blob.obj", scene)
    _, hit = positions(se.Session(scene))
    grey = se.Session(scene).render(spp=4)
    assert np.array_equal(se.Session(scene, kd=0.6, ks=0.4).render(spp=4), grey)
    red = se.Session(scene, kd="0.8, 0.1, 0.1", ks=0).render(spp=4)
    r, g, b = (red[..., c][hit] for c in range(3))
    assert r.mean() > 4 * g.mean() and np.allclose(g, b)
    blue = se.Session(scene, kd=0, ks="0, 0, 0.9").render(spp=4)  # only the highlight
    assert blue[..., 2].max() > 0.2 and blue[..., :2].max() == 0
    code, _, err = _run(["render", str(scene), "-D", "kd=1,2", "-o",
                         str(tmp_path / "x.png")], capsys)
    assert code != 0 and "kd=1,2" in err and len(err.strip().splitlines()) == 1


def test_an_existing_scene_needs_force(tmp_path, capsys):
    p, f, _ = lumpy_sphere(2)
    write_obj(tmp_path / "m.obj", p, f)
    scene = tmp_path / "scene.xml"
    scene.write_text("precious")
    code, out, err = _run(["new", str(tmp_path / "m.obj"), "-o", str(scene)], capsys)
    assert code == 2 and out == ""
    assert err.splitlines() == [f"shadeedit: error: {scene} exists; add --force to overwrite it"]
    assert scene.read_text() == "precious"
    _new(capsys, tmp_path / "m.obj", scene, "--force")
    assert scene.read_text().startswith("<?xml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.obj", "scene.xml"]


def _bad_ply(path):
    p, f, _ = lumpy_sphere(1)
    f[0, 0] = 10**6  # a face index past the vertices: Mitsuba's loader would crash
    write_ply(path, p, f)


@pytest.mark.parametrize("case, words", [
    ("missing", "mesh file not found"),
    ("folder", "is a folder"),
    ("stl", "PLY or OBJ"),
    ("bad face", "face"),
    ("output txt", ".xml"),
    ("output is the mesh", "input"),
    ("output folder missing", "does not exist"),
    ("output is a folder", "give a file name such as"),  # ... DIR/scene.xml, checked below
])
def test_bad_input_is_one_line(tmp_path, capsys, case, words):
    p, f, _ = lumpy_sphere(1)
    write_obj(tmp_path / "ok.obj", p, f)
    mesh, out = tmp_path / "ok.obj", tmp_path / "scene.xml"
    if case == "missing":
        mesh = tmp_path / "nowhere.obj"
    elif case == "folder":
        mesh = tmp_path
    elif case == "stl":
        mesh = tmp_path / "m.stl"
        mesh.write_text("solid m\nendsolid m\n")
    elif case == "bad face":
        mesh = tmp_path / "bad.ply"
        _bad_ply(mesh)
    elif case == "output txt":
        out = tmp_path / "scene.txt"
    elif case == "output is the mesh":
        out = tmp_path / "ok.xml"
        out.hardlink_to(mesh)
    elif case == "output folder missing":
        out = tmp_path / "no" / "scene.xml"
    elif case == "output is a folder":
        out = tmp_path
        words += f" {tmp_path / 'scene.xml'}"  # a scene's name, not render.xml
    before = sorted(p.name for p in tmp_path.iterdir())
    code, printed, err = _run(["new", str(mesh), "-o", str(out)], capsys)
    assert code == 2 and printed == "", err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("shadeedit: error: "), err
    assert words in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_it_says_which_way_up_it_took_the_mesh(tmp_path, capsys):
    """A file does not say which way its mesh stands: the default (z) comes with the hint
    for y-up files, an explicit --up without it; both say how to turn the camera."""
    p, f, _ = torus()
    write_ply(tmp_path / "ring.ply", p, f)
    out = _new(capsys, tmp_path / "ring.ply", tmp_path / "a.xml")
    assert "taken as z-up (lying on its side? many OBJ files are y-up: --up y)" in out
    assert "-D azimuth=DEGREES (default 35)" in out
    out = _new(capsys, tmp_path / "ring.ply", tmp_path / "b.xml", "--up", "y")
    assert "taken as y-up;" in out and "lying on its side" not in out
