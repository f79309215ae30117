"""The `shadeedit` command: render, demo, doctor, and one-line errors for bad input."""

import json
import os
import subprocess
import sys

import mitsuba as mi
import numpy as np
import pytest
from conftest import ROOT, SPHERE_XML

import mi_shadeedit as se
from mi_shadeedit.cli import main

NO_SHADEEDIT = ROOT / "tests" / "data" / "no_shadeedit.xml"
GOOD_DRAG = {"type": "drag", "source": [-0.18, -0.967, 0.18], "target": [0.051, -0.997, -0.051],
             "kernel": "wendland", "radius": 0.8}


def _edit_file(tmp_path, edits=(GOOD_DRAG,), **top):
    data = {"version": 1, "mode": "sequential", "edits": list(edits), **top}
    path = tmp_path / "edits.json"
    path.write_text(json.dumps(data))
    return path


def test_render_png_and_exr_match_the_api(tmp_path):
    edits = _edit_file(tmp_path)
    exr = tmp_path / "out.exr"
    args = [str(SPHERE_XML), "--edits", str(edits), "--spp", "2", "--resolution", "40x30"]
    assert main(["render", *args, "-o", str(exr)]) == 0
    got = np.array(mi.Bitmap(str(exr)))
    s = se.Session(SPHERE_XML)
    s.load_edits(edits)
    want = s.render(spp=2, resolution=(40, 30), progress=True)  # the CLI renders in passes
    assert got.shape == (30, 40, 3)
    np.testing.assert_allclose(got, want, atol=1e-6)
    png = tmp_path / "out.png"
    assert main(["render", *args, "-o", str(png)]) == 0
    assert np.array(mi.Bitmap(str(png))).shape == (30, 40, 3)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_render_scene_parameters(tmp_path):
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    common = [str(SPHERE_XML), "--spp", "1", "--resolution", "32x32"]
    assert main(["render", *common, "-o", str(a)]) == 0
    assert main(["render", *common, "-o", str(b), "-D", "ks=0", "-D", "azimuth=30"]) == 0
    assert not np.array_equal(np.array(mi.Bitmap(str(a))), np.array(mi.Bitmap(str(b))))


def test_demo_writes_four_panels(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["demo", "-o", str(out), "--spp", "1", "--size", "48"]) == 0
    image = np.array(mi.Bitmap(str(out)))
    assert image.shape == (48, 4 * 48 + 3 * 4, 3)
    panels = [image[:, i * 52:i * 52 + 48].astype(float) for i in range(4)]
    assert np.abs(panels[0] - panels[1]).max() > 20  # the edit shows
    assert "(a) unedited" in capsys.readouterr().out


def test_version(capsys):
    # (It said "the following arguments are required: command".)
    with pytest.raises(SystemExit) as done:  # as --help does
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"shadeedit {se.__version__}"


def test_doctor(capsys):
    assert main(["doctor"]) == 0
    out = capsys.readouterr().out
    for word in ("variant", "llvm", "threads", "kernel cache"):
        assert word in out
    llvm = next(line for line in out.splitlines() if line.startswith("llvm "))
    major = int(llvm.split()[1].split(".")[0])
    assert major >= 16


def test_progress_bar_for_long_renders(monkeypatch, capsys):
    # Pretend every pass takes 0.3 s: the bar appears once the render is estimated over 1 s.
    import mi_shadeedit.rendering as rendering_mod  # Session.render renders passes there

    clock = iter(range(10_000))
    monkeypatch.setattr(rendering_mod.time, "perf_counter", lambda: 0.3 * next(clock))
    s = se.Session(SPHERE_XML, width=16, height=16)
    s.render(spp=8, progress=True)
    assert "8/8" in capsys.readouterr().err
    s.render(spp=1, progress=True)  # a single pass: no bar
    assert capsys.readouterr().err == ""


def test_shape_option_selects_the_edited_shape(tmp_path):
    out = tmp_path / "o.exr"
    assert main(["render", str(SPHERE_XML), "--shape", "sphere", "--edits",
                 str(_edit_file(tmp_path)), "--spp", "1", "--resolution", "16x16",
                 "-o", str(out)]) == 0


def test_progress_render_averages_passes():
    s = se.Session(SPHERE_XML, width=32, height=32)
    a = s.render(spp=8, progress=True)
    b = s.render(spp=64)
    assert np.abs(a - b).mean() < 0.01


# ------------------------------------------------------------------------- bad input
BAD_EDITS = {
    "malformed JSON": "{not json",
    "wrong version": json.dumps({"version": 4, "edits": []}),
    "NaN coordinate": '{"version": 1, "edits": [{"type": "drag", "source": [NaN, 0, 1],'
                      ' "target": [0, 0, 1]}]}',
    "source off the surface": json.dumps({"version": 1, "edits": [
        {**GOOD_DRAG, "source": [3.0, 0.0, 0.0]}]}),
    "target off the surface": json.dumps({"version": 1, "edits": [
        {**GOOD_DRAG, "target": [0.0, 0.0, 0.0]}]}),
    "unknown kernel": json.dumps({"version": 1, "edits": [{**GOOD_DRAG, "kernel": "gauss"}]}),
    "negative radius": json.dumps({"version": 1, "edits": [{**GOOD_DRAG, "radius": -1}]}),
    "unknown mode": json.dumps({"version": 1, "mode": "sum", "edits": []}),
    "not a list": json.dumps({"version": 1, "edits": {"a": 1}}),
    "two coordinates": json.dumps({"version": 1, "edits": [{**GOOD_DRAG, "source": [0, 1]}]}),
}


def _fails_cleanly(tmp_path, capsys, argv, out):
    out.write_bytes(b"precious")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("shadeedit: error: "), err
    assert out.read_bytes() == b"precious"  # existing output untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        p.name for p in tmp_path.iterdir() if not p.name.startswith("."))
    return err[0]


@pytest.mark.parametrize("case", sorted(BAD_EDITS))
def test_bad_edit_files(tmp_path, capsys, case):
    edits = tmp_path / "edits.json"
    edits.write_text(BAD_EDITS[case])
    out = tmp_path / "out.png"
    msg = _fails_cleanly(tmp_path, capsys, ["render", str(SPHERE_XML), "--edits", str(edits),
                                            "--spp", "1", "-o", str(out)], out)
    assert "edits.json" in msg


@pytest.mark.parametrize("argv, words", [
    (["render", "nowhere.xml"], "not found"),
    (["render", str(NO_SHADEEDIT), "--edits", str(ROOT / "scenes" / "fig1_edits.json")],
     "no shape with a shadeedit material"),
    (["render", str(SPHERE_XML), "--edits", "missing.json"], "not found"),
    (["render", str(SPHERE_XML), "-D", "ks=banana"], "cannot load scene"),
    (["render", str(SPHERE_XML), "-D", "azimuth=forty"],
     "the scene parameter azimuth=forty is not a valid value: line "),
    (["render", "spheer"], "scene file not found: spheer (did you mean sphere? bundled scenes:"),
    (["render", str(SPHERE_XML), "-D", "azimth=40"],
     "no <default> parameter for azimth=40 (did you mean azimuth? its parameters: spp,"),
    (["render", str(SPHERE_XML), "-D", "n=-4"], "exponent must be a number >= 0"),
    (["render", str(SPHERE_XML), "-D", "kd=-1"], "kd must be finite and >= 0"),
    (["render", str(SPHERE_XML), "--variant", "scalar_mono"], "variant"),
    (["render", str(SPHERE_XML), "--shape", "teapot"], "no editable shape 'teapot'"),
    (["render", str(SPHERE_XML), "--variant", "nonsense"], "unknown Mitsuba variant"),
])
def test_bad_scenes_and_options(tmp_path, capsys, argv, words):
    out = tmp_path / "out.png"
    msg = _fails_cleanly(tmp_path, capsys, [*argv, "-o", str(out)], out)
    assert words in msg


def test_bad_output_paths(tmp_path, capsys):
    assert main(["render", str(SPHERE_XML), "-o", str(tmp_path / "out.gif")]) == 2
    assert main(["render", str(SPHERE_XML), "-o", str(tmp_path / "no" / "out.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("shadeedit: error: ") for e in err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [
    ["render", str(SPHERE_XML), "--resolution", "abc"],
    ["render", str(SPHERE_XML), "--spp", "0"],
    ["render", str(SPHERE_XML), "-D", "novalue"],
    ["frobnicate"],
])
def test_bad_arguments_exit_2(argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2


def test_pixel_drag_off_the_object():
    s = se.Session(SPHERE_XML, width=64, height=64)
    with pytest.raises(se.ShadeEditError, match="not on an editable object"):
        s.drag_pixels((0, 0), (32, 32))
    with pytest.raises(se.ShadeEditError, match="finite"):
        s.drag_pixels((float("nan"), 3), (32, 32))
    assert len(s.edits) == 0
    # Ending off the object is fine: the drag goes to the object point nearest the ray.
    g = s.drag_pixels((32, 32), (63, 32))
    assert abs(np.linalg.norm(g.target) - 1) < 1e-5


def test_api_errors_are_one_line():
    with pytest.raises(se.ShadeEditError) as e:
        se.Drag((0, 0, float("inf")), (0, 0, 1))
    assert "\n" not in str(e.value)
    with pytest.raises(se.ShadeEditError):
        se.Edits().lookup(np.zeros((3, 2)))
    with pytest.raises(se.ShadeEditError):
        se.Edits().lookup(np.full((3, 3), np.nan))
    with pytest.raises(se.ShadeEditError, match="off the surface"):
        se.Session(SPHERE_XML, width=8, height=8).drag((0, 0, 0.2), (0, 0, 1))


def test_an_unknown_keyword_or_a_missing_argument_is_a_shadeediterror_naming_it(tmp_path):
    from mi_shadeedit import inverse as inv
    from mi_shadeedit.edits import Rotate, Scale

    s = se.Session(SPHERE_XML, width=8, height=8)
    calls = {
        "Session.render": lambda: s.render(bogus=1),
        "Session.camera": lambda: s.camera(bogus=1),
        "Session.save_edits": lambda: s.save_edits(tmp_path / "e.json", bogus=1),
        "Session.undo": lambda: s.undo(bogus=1),
        "Session.edit": lambda: s.edit(se.Drag((0, 0, 1), (0, 0.1, 1)), bogus=1),
        "Drag": lambda: se.Drag((0, 0, 1), (0, 0.1, 1), bogus=1),
        "Scale": lambda: Scale((0, 0, 1), 1.2, 0.5, bogus=1),
        "Rotate": lambda: Rotate((0, 0, 1), 30.0, 0.5, bogus=1),
        "Edits": lambda: se.Edits(bogus=1),
        "Target": lambda: inv.Target(np.zeros((8, 8, 3)), bogus=1),
    }
    for what, call in calls.items():
        with pytest.raises(se.ShadeEditError, match=f"^{what}: .*'bogus'$"):
            call()
    with pytest.raises(se.ShadeEditError, match="^Session.pick: missing a required argument: 'x'"):
        s.pick()
    assert len(s.edits) == 0 and not (tmp_path / "e.json").exists()


def test_console_script_exit_code(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mi_shadeedit.cli", "render", "nowhere.xml",
                        "-o", str(tmp_path / "x.png")], capture_output=True, text=True)
    assert r.returncode == 2
    # One line; a bare name may have meant a bundled scene: they are listed.
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("shadeedit: error: scene file not found: nowhere.xml (bundled"
                           " scenes: ") and "sphere" in line, line


def test_outputs_get_ordinary_permissions(tmp_path):
    out, edits = tmp_path / "o.png", tmp_path / "e.json"
    assert main(["render", str(SPHERE_XML), "--spp", "1", "--resolution", "8x8",
                 "-o", str(out)]) == 0
    se.Edits().save(edits)
    umask = os.umask(0)
    os.umask(umask)
    for p in (out, edits):
        assert p.stat().st_mode & 0o777 == 0o666 & ~umask


def test_labels_stamp_glyphs():
    from mi_shadeedit.labels import label

    blank = np.zeros((40, 80, 3), np.float32)
    out = label(blank, "(d)", scale=2)
    assert out[:, :, 0].sum() > 20 and (out[20:] == 0).all()  # top left only
    assert np.array_equal(blank, np.zeros_like(blank))  # the input is left alone


def test_render_background(tmp_path, capsys):
    out = tmp_path / "grey.exr"
    args = ["render", str(SPHERE_XML), "--spp", "1", "--resolution", "24x24"]
    assert main([*args, "--background", "0.25", "-o", str(out)]) == 0
    corner = np.array(mi.Bitmap(str(out)))[0, 0]
    np.testing.assert_allclose(corner, [0.25] * 3, atol=1e-6)
    for bad in ("-1", "nan", "1,2", "grey"):
        with pytest.raises(SystemExit) as e:
            main([*args, "--background", bad, "-o", str(tmp_path / "bad.exr")])
        assert e.value.code == 2
        assert "--background" in capsys.readouterr().err
    assert not (tmp_path / "bad.exr").exists()
