"""Every misuse of the Python API is a ShadeEditError naming the argument (issue 13, task 1).

One table of (description, call, word): each call gets the paper's sphere at 8x8 (one Session
for the whole table) and a fresh temporary folder, and must raise ShadeEditError with a
one-line message that holds ``word``, the name of the argument that was wrong. The failed
call must leave the session as it was: no edit pushed, no drag in progress.

Kinds covered: wrong types, None, unknown keyword arguments, NaN, folders given as files,
missing folders for outputs, sizes over the limits (also a passed sensor's film). What
``tests/test_badinput.py`` already covers (``values``, ``fileio.check_resolution``, the spp and
seed of ``Session.render``) is not repeated here.
"""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np
import pytest
from conftest import SPHERE_XML

import mi_shadeedit as se

NAN = float("nan")
#: Two points on the unit sphere (the mesh's vertices are on it), facing the camera.
A, B = (-0.18, -0.967, 0.18), (0.051, -0.997, -0.051)
FIG1 = SPHERE_XML.parent / "fig1_edits.json"


def _huge_sensor():
    return mi.load_dict({"type": "perspective",
                         "film": {"type": "hdrfilm", "width": 100_000, "height": 100_000}})


def _preview(s, target):
    drag = s.begin_drag(A)
    try:
        drag.preview(target)
    finally:
        drag.cancel()


# (description, call(session, tmp_path), the argument's name in the message)
CASES = [
    # ------------------------------------------------------------- Session(...)
    ("Session(None)", lambda s, d: se.Session(None), "scene_path"),
    ("Session(123)", lambda s, d: se.Session(123), "scene_path"),
    ("Session('')", lambda s, d: se.Session(""), "scene_path"),
    ("Session(a folder)", lambda s, d: se.Session(d), "scene_path"),
    ("Session mode=None", lambda s, d: se.Session(SPHERE_XML, mode=None), "mode"),
    ("Session mode unknown", lambda s, d: se.Session(SPHERE_XML, mode="sum"), "mode"),
    ("Session shape=3", lambda s, d: se.Session(SPHERE_XML, shape=3), "shape"),
    ("Session variant=3", lambda s, d: se.Session(SPHERE_XML, variant=3), "variant"),
    ("Session width='abc'", lambda s, d: se.Session(SPHERE_XML, width="abc"), "width"),
    ("Session width=None", lambda s, d: se.Session(SPHERE_XML, width=None), "width"),
    ("Session width over the limit",
     lambda s, d: se.Session(SPHERE_XML, width=100_000, height=8), "width"),
    ("Session height NaN", lambda s, d: se.Session(SPHERE_XML, width=8, height=NAN), "height"),
    ("Session scene parameter None", lambda s, d: se.Session(SPHERE_XML, ks=None), "ks"),
    ("Session scene parameter NaN", lambda s, d: se.Session(SPHERE_XML, ks=NAN), "ks"),
    ("Session scene parameter a dict", lambda s, d: se.Session(SPHERE_XML, ks={}), "ks"),
    ("Session unknown scene parameter", lambda s, d: se.Session(SPHERE_XML, bogus=1), "bogus"),
    # -------------------------------------------------------- load_edits, Edits
    ("load_edits(123)", lambda s, d: se.load_edits(123), "path"),
    ("load_edits(None)", lambda s, d: se.load_edits(None), "path"),
    ("load_edits(a folder)", lambda s, d: se.load_edits(d), "path"),
    ("load_edits(missing file)", lambda s, d: se.load_edits(d / "missing.json"), "path"),
    ("load_edits shape=3", lambda s, d: se.load_edits(FIG1, shape=3), "shape"),
    ("Edits(None)", lambda s, d: se.Edits(None), "drags"),
    ("Edits(an unknown kind)", lambda s, d: se.Edits([{"type": "smudge"}]), "type"),
    ("Edits mode unknown", lambda s, d: se.Edits(mode="sum"), "mode"),
    ("Edits.push(None)", lambda s, d: se.Edits().push(None), "drag"),
    ("Edits.lookup('abc')", lambda s, d: se.Edits().lookup("abc"), "points"),
    ("Edits.lookup NaN", lambda s, d: se.Edits().lookup([[NAN, 0, 1]]), "points"),
    ("Edits.lookup surface='sphere'",
     lambda s, d: se.Edits().lookup([[0, 0, 1]], surface="sphere"), "surface"),
    ("Edits.save(a folder)", lambda s, d: se.Edits().save(d), "path"),
    ("Edits.save into a missing folder",
     lambda s, d: se.Edits().save(d / "missing" / "e.json"), "path"),
    ("Edits.save shape=3", lambda s, d: se.Edits().save(d / "e.json", shape=3), "shape"),
    ("Edits.from_file(None)", lambda s, d: se.Edits.from_file(None), "file"),
    # ------------------------------------------------------------------ edits
    ("drag(..., bogus=1)", lambda s, d: s.drag(A, B, bogus=1), "bogus"),
    ("drag source None", lambda s, d: s.drag(None, B), "source"),
    ("drag target NaN", lambda s, d: s.drag(A, (NAN, 0, 0)), "target"),
    ("drag radius NaN", lambda s, d: s.drag(A, B, radius=NAN), "radius"),
    ("drag shape=[]", lambda s, d: s.drag(A, B, shape=[]), "shape"),
    ("edit({'type': []})", lambda s, d: s.edit({"type": []}), "type"),
    ("edit with shape []",
     lambda s, d: s.edit({"type": "drag", "shape": [], "source": A, "target": B}), "shape"),
    ("edit(None)", lambda s, d: s.edit(None), "edit"),
    ("begin_drag(None)", lambda s, d: s.begin_drag(None), "source"),
    ("begin_drag(..., bogus=1)", lambda s, d: s.begin_drag(A, bogus=1), "bogus"),
    ("begin_drag radius -1", lambda s, d: s.begin_drag(A, radius=-1), "radius"),
    ("preview(None)", lambda s, d: _preview(s, None), "target"),
    ("drag_pixels start None", lambda s, d: s.drag_pixels(None, (4, 4)), "start"),
    ("drag_pixels end of 3 numbers", lambda s, d: s.drag_pixels((4, 4), (1, 2, 3)), "end"),
    ("drag_pixels(..., bogus=1)", lambda s, d: s.drag_pixels((4, 4), (5, 5), bogus=1),
     "bogus"),
    ("drag_pixels start off the image", lambda s, d: s.drag_pixels((500, 500), (5, 5)),
     "outside the"),
    ("apply an unknown shape", lambda s, d: s.apply("teapot"), "shape"),
    ("editable(3)", lambda s, d: s.editable(3), "shape"),
    # ------------------------------------------------------------ edit files
    ("save_edits(a folder)", lambda s, d: s.save_edits(d), "path"),
    ("save_edits(None)", lambda s, d: s.save_edits(None), "path"),
    ("save_edits into a missing folder", lambda s, d: s.save_edits(d / "no" / "e.json"), "path"),
    ("load_edits(a folder) on a session", lambda s, d: s.load_edits(d), "path"),
    # --------------------------------------------------------------- render
    ("render resolution 100000x100000",
     lambda s, d: s.render(spp=1, resolution=(100_000, 100_000)), "resolution"),
    ("render resolution NaN", lambda s, d: s.render(spp=1, resolution=(8, NAN)), "resolution"),
    ("render resolution '8x8'", lambda s, d: s.render(spp=1, resolution="8x8"), "resolution"),
    ("render resolution 8.5", lambda s, d: s.render(spp=1, resolution=(8.5, 8)), "resolution"),
    ("render a sensor with a huge film", lambda s, d: s.render(spp=1, sensor=_huge_sensor()),
     "sensor"),
    ("render sensor='camera'", lambda s, d: s.render(spp=1, sensor="camera"), "sensor"),
    ("render progress='yes'", lambda s, d: s.render(spp=1, progress="yes"), "progress"),
    ("render background NaN", lambda s, d: s.render(spp=1, background=NAN), "background"),
    # --------------------------------------------------------- camera, pick
    ("camera 100000x100000", lambda s, d: s.camera((100_000, 100_000)), "resolution"),
    ("camera azimuth NaN", lambda s, d: s.camera(azimuth=NAN), "azimuth"),
    ("camera elevation '10'", lambda s, d: s.camera(elevation="10"), "elevation"),
    ("camera center NaN", lambda s, d: s.camera(azimuth=10, center=(NAN, 0, 0)), "center"),
    ("camera base of 3 numbers", lambda s, d: s.camera(base=[1, 2, 3]), "base"),
    ("camera alpha='yes'", lambda s, d: s.camera(alpha="yes"), "alpha"),
    ("pick NaN", lambda s, d: s.pick(NAN, 0), "(x, y)"),
    ("pick None", lambda s, d: s.pick(None, 0), "(x, y)"),
    ("pick sensor='camera'", lambda s, d: s.pick(1, 1, sensor="camera"), "sensor"),
    ("pick an unknown shape", lambda s, d: s.pick(1, 1, shape="teapot"), "shape"),
    ("center of an unknown shape", lambda s, d: s.center("teapot"), "shape"),
]


@pytest.fixture(scope="module")
def session():
    return se.Session(SPHERE_XML, width=8, height=8)


def test_the_table_is_long_enough():
    assert len(CASES) >= 36
    assert len({name for name, _, _ in CASES}) == len(CASES)


@pytest.mark.parametrize("name, call, word", CASES, ids=[c[0] for c in CASES])
def test_misuse_is_a_shadeedit_error(session, tmp_path, name, call, word):
    with pytest.raises(se.ShadeEditError) as e:
        call(session, tmp_path)
    message = str(e.value)
    assert "\n" not in message, message
    assert word in message, (word, message)
    assert session.edit_count == 0 and session._in_progress is None  # noqa: SLF001
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing was written


def test_the_same_calls_done_right_work(session, tmp_path):
    """The arguments the table spoils, given right (so the errors are about them)."""
    session.drag(A, B, radius=0.8)
    session.save_edits(tmp_path / "e.json")
    assert len(se.load_edits(tmp_path / "e.json", shape="sphere")) == 1
    session.load_edits(tmp_path / "e.json")
    image = session.render(spp=1, resolution=(8, 6), progress=False, background=0.1)
    assert image.shape == (6, 8, 3)
    cam = session.camera((8, 8), azimuth=10, elevation=5, alpha=True, center=(0, 0, 0))
    assert session.render(spp=1, sensor=cam).shape == (8, 8, 3)
    assert session.pick(4, 4, sensor=cam) is not None
    assert math.isfinite(se.Edits().lookup([[0, 0, 1]])[0][2])
    session.undo()
    assert session.edit_count == 0


def test_the_editor_without_its_extra_is_a_missing_attribute(monkeypatch):
    # hasattr() says False (it raised the MissingExtra), and the attribute still says
    # what to install.
    import sys

    from mi_shadeedit.errors import MissingExtra

    monkeypatch.setitem(sys.modules, "anywidget", None)  # as if not installed
    monkeypatch.delitem(sys.modules, "mi_shadeedit.widget", raising=False)
    assert not hasattr(se, "Editor")
    with pytest.raises(MissingExtra, match="editor"):
        se.Editor  # noqa: B018


def test_write_image_writes_png_and_exr_and_refuses_nan(tmp_path):
    image = np.zeros((4, 6, 3), np.float32)
    image[1, 2] = (0.5, 0.25, 1.0)
    se.write_image(tmp_path / "a.exr", image)
    assert np.array_equal(np.array(mi.Bitmap(str(tmp_path / "a.exr")))[..., :3], image)
    se.write_image(tmp_path / "a.png", image)
    assert np.array(mi.Bitmap(str(tmp_path / "a.png"))).shape[:2] == (4, 6)
    image[0, 0] = np.nan
    with pytest.raises(se.ShadeEditError, match="NaN"):
        se.write_image(tmp_path / "b.png", image)
    assert not (tmp_path / "b.png").exists()


@pytest.mark.parametrize("image, words", [
    (np.zeros((4, 4)), "must be (H, W, 3) or (H, W, 4)"),  # said "NaN or Inf" before
    (np.zeros(4), "got shape (4,)"),
    (np.zeros((4, 4, 5)), "got shape (4, 4, 5)"),  # was Mitsuba's Bitmap::rebuild_struct()
    (np.zeros((0, 4, 3)), "got shape (0, 4, 3)"),
    ([[1, 2], [3, 4]], "must be (H, W, 3)"),
    ("abc", "array of numbers, got str"),
    (None, "array of numbers, got NoneType"),
    (np.zeros((4, 4, 3), complex), "array of numbers"),  # was a raw TypeError
    (np.zeros((4, 4, 3), bool), "array of numbers"),
    (np.full((4, 4, 3), 200), "must hold linear floats"),  # was written black
    (np.full((4, 4, 3), 128, np.uint8), "must hold linear floats"),
    (np.full((4, 4, 3), np.inf, np.float32), "NaN or Inf"),
])
def test_write_image_refuses_what_is_not_a_linear_image_in_one_line(tmp_path, image, words):
    with pytest.raises(se.ShadeEditError) as caught:
        se.write_image(tmp_path / "x.png", image)
    message = str(caught.value)
    assert words in message and "\n" not in message and "nothing was written" in message
    assert list(tmp_path.iterdir()) == []


def test_write_image_names_the_formats_it_writes(tmp_path):
    # (It was Mitsuba's "[Bitmap] Bitmap::write(): unsupported bitmap file extension".)
    with pytest.raises(se.ShadeEditError, match=r"x\.txt: an image is \.png, \.exr"):
        se.write_image(tmp_path / "x.txt", np.zeros((2, 2, 3), np.float32))
    se.write_image(tmp_path / "y.PNG", np.zeros((2, 2, 4), np.float32))  # RGBA, any case
    assert [p.name for p in tmp_path.iterdir()] == ["y.PNG"]
