"""Every bad input gets one clear line, exit status 2, and nothing is lost (issue 7, section 3).

One table of command lines, each run in a fresh temporary folder that holds an existing output
file (``out.png``, contents ``precious``) and whatever the case needs. Every case must exit with
status 2, print exactly one line on stderr (``shadeedit: error: ...``, naming the problem), no
traceback, and leave every file in the folder (and the bundled scenes) byte for byte unchanged,
with no temporary ``.shadeedit-*`` file left behind.

A second table calls the checking API (``values``, ``fileio``, ``rendering``, ``Session``)
directly: each call must raise ShadeEditError with a one-line message.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest
from conftest import ROOT, SPHERE_XML

import mi_shadeedit as se
from mi_shadeedit import fileio, rendering, values
from mi_shadeedit.cli import main

SPHERE = str(SPHERE_XML)
FAST = ["--spp", "1", "--resolution", "16x16"]
GOOD_DRAG = {"type": "drag", "source": [-0.18, -0.967, 0.18], "target": [0.051, -0.997, -0.051],
             "kernel": "wendland", "radius": 0.8}
PRECIOUS = b"precious"

# File kinds a case can ask for, besides plain contents (str or bytes).
DIR, FIFO = "<dir>", "<fifo>"


@dataclass(frozen=True)
class Link:
    target: str
    hard: bool = False


@dataclass(frozen=True)
class ReadOnly:
    data: bytes


@dataclass
class Case:
    argv: list[str]  # "{d}" stands for the case's folder
    words: str  # must appear in the error line
    files: dict = field(default_factory=dict)


def render(*extra: str, out: str = "out.png") -> list[str]:
    """A fast render of the paper's sphere with ``extra`` options (later options win)."""
    return ["render", SPHERE, *FAST, *extra, "-o", f"{{d}}/{out}"]


def edit_text(drag_changes: dict | None = None, **top) -> str:
    drag = {**GOOD_DRAG, **(drag_changes or {})}
    return json.dumps({"version": 1, "mode": "sequential", "edits": [drag], **top})


def edits_case(text: str | bytes, words: str) -> Case:
    """A render with ``text`` as its edit file (edits.json)."""
    return Case(render("--edits", "{d}/edits.json"), words, {"edits.json": text})


BIG_INT = "9" * 309
DEEP = "[" * 100_000 + "]" * 100_000

CLI_CASES: dict[str, Case] = {
    # ------------------------------------------------------ numbers out of range
    "spp 0": Case(render("--spp", "0"), "spp"),
    "spp negative": Case(render("--spp", "-3"), "spp"),
    "spp 2**32": Case(render("--spp", "4294967296"), "spp"),
    "spp fraction": Case(render("--spp", "1.5"), "integer"),
    "spp word": Case(render("--spp", "many"), "spp"),
    "spp nan": Case(render("--spp", "nan"), "finite"),
    "spp 1e999": Case(render("--spp", "1e999"), "too large"),
    "spp 5000 digits": Case(render("--spp", "9" * 5000), "too large"),
    "seed -1": Case(render("--seed", "-1"), "seed"),
    "seed 2**32": Case(render("--seed", "4294967296"), "seed"),
    "seed fraction": Case(render("--seed", "0.5"), "integer"),
    "resolution 0x0": Case(render("--resolution", "0x0"), "width"),
    "resolution 70000x70000": Case(render("--resolution", "70000x70000"), "16384"),
    "resolution 1x64000000": Case(render("--resolution", "1x64000000"), "16384"),
    "resolution 10000x10000 pixels": Case(render("--resolution", "10000x10000"), "2**26"),
    "resolution negative": Case(render("--resolution", "-16x16"), "width"),
    "resolution word": Case(render("--resolution", "abc"), "WxH"),
    "resolution three parts": Case(render("--resolution", "16x16x16"), "WxH"),
    "resolution missing height": Case(render("--resolution", "16x"), "height"),
    "background negative": Case(render("--background", "-1"), "--background"),
    "background nan": Case(render("--background", "nan"), "--background"),
    "background 1e39": Case(render("--background", "1e39"), "too large"),
    "background two values": Case(render("--background", "1,2"), "--background"),
    "scene default size too big": Case(
        ["render", SPHERE, "--spp", "1", "-D", "width=70000", "-D", "height=70000",
         "-o", "{d}/out.png"], "image width"),
    "scene spp 0": Case(["render", SPHERE, "--resolution", "16x16", "-D", "spp=0",
                         "-o", "{d}/out.png"], "spp"),
    # Mitsuba's XML parser said "No document element found (line 1924, ...)".
    "scene is a mesh": Case(["render", "{d}/bunny.ply", *FAST, "-o", "{d}/out.png"],
                            "bunny.ply is a mesh, not a scene: `shadeedit new",
                            {"bunny.ply": "ply\nformat ascii 1.0\nend_header\n"}),
    # One of the two used to win without a word.
    "resolution and D width": Case(render("-D", "width=64"),
                                   "both --resolution and -D width= set the image size"),
    "spp and D spp": Case(render("-D", "spp=4"),
                          "both --spp and -D spp= set the samples per pixel"),
    "demo size 0": Case(["demo", "--size", "0", "-o", "{d}/out.png"], "size"),
    "demo size 5000": Case(["demo", "--size", "5000", "-o", "{d}/out.png"], "size"),
    "demo spp 0": Case(["demo", "--spp", "0", "-o", "{d}/out.png"], "spp"),
    # ----------------------------------------------------------------- arguments
    "D without value": Case(render("-D", "novalue"), "KEY=VALUE"),
    "D without name": Case(render("-D", "=1"), "KEY=VALUE"),
    "D name with space": Case(render("-D", "a b=1"), "parameter name"),
    "D reserved variant": Case(render("-D", "variant=llvm_ad_rgb"), "--variant"),
    "D reserved shape": Case(render("-D", "shape=sphere"), "--shape"),
    "unknown option": Case(render("--frobnicate"), "unrecognized"),
    "unknown command": Case(["frobnicate"], "invalid choice"),
    "no command": Case([], "required"),
    "no scene": Case(["render"], "required"),
    # ------------------------------------------------------ edit files: numbers
    "radius 309 digits": edits_case(edit_text({"radius": int(BIG_INT)}), "309-digit"),
    "coordinate 1e39": edits_case(edit_text({"target": [0.051, -0.997, 1e39]}), "too large"),
    "radius 1e999": edits_case(edit_text().replace("0.8", "1e999"), "1e999"),
    "radius NaN literal": edits_case(edit_text().replace("0.8", "NaN"), "NaN"),
    "radius Infinity literal": edits_case(edit_text().replace("0.8", "-Infinity"), "Infinity"),
    "radius negative": edits_case(edit_text({"radius": -1}), "radius"),
    "radius zero": edits_case(edit_text({"radius": 0}), "radius"),
    "radius 1e-50": edits_case(edit_text({"radius": 1e-50}), "radius"),
    "coordinate NaN": edits_case(edit_text().replace("0.18]", "NaN]"), "NaN"),
    "integer 5000 digits": edits_case(edit_text().replace("0.8", "9" * 5000), "digits"),
    # ------------------------------------------------------- edit files: types
    "radius string": edits_case(edit_text({"radius": "0.5"}), "string"),
    "radius true": edits_case(edit_text({"radius": True}), "boolean"),
    "radius object": edits_case(edit_text({"radius": {"r": 1}}), "radius"),
    "radius list": edits_case(edit_text({"radius": [0.5]}), "radius"),
    "source string 001": edits_case(edit_text({"source": "001"}), "string"),
    "source with a boolean": edits_case(edit_text({"source": [0, True, 1]}), "boolean"),
    "source two numbers": edits_case(edit_text({"source": [0, 1]}), "3 numbers"),
    "source four numbers": edits_case(edit_text({"source": [0, 0, 1, 0]}), "3 numbers"),
    "source object": edits_case(edit_text({"source": {"x": 0}}), "source"),
    "source null": edits_case(edit_text({"source": None}), "source"),
    "kernel unknown": edits_case(edit_text({"kernel": "gauss"}), "kernel"),
    "kernel number": edits_case(edit_text({"kernel": 3}), "kernel"),
    "mode unknown": edits_case(edit_text(mode="sum"), "mode"),
    "mode number": edits_case(edit_text(mode=1), "mode"),
    "version string": edits_case(edit_text(version="1"), "version"),
    "version true": edits_case(edit_text(version=True), "version"),
    "version 99": edits_case(edit_text(version=99), "version"),
    "edits an object": edits_case(json.dumps({"version": 1, "edits": {"a": 1}}), "list"),
    "edits null": edits_case(json.dumps({"version": 1, "edits": None}), "list"),
    "edit not an object": edits_case(json.dumps({"version": 1, "edits": [7]}), "edits.json"),
    "top level list": edits_case("[]", "edits.json"),
    "top level string": edits_case('"drag"', "edits.json"),
    "unknown field": edits_case(edit_text(colour="red"), "colour"),
    "duplicate key": edits_case(edit_text().replace('"version": 1', '"version": 1, "version": 1'),
                                "duplicate key"),
    "source off the surface": edits_case(edit_text({"source": [3.0, 0.0, 0.0]}), "edits.json"),
    # --------------------------------------------------- edit files: structure
    "nested 100000 deep": edits_case(DEEP, "nested too deeply"),
    "nested 65 deep": edits_case("[" * 65 + "]" * 65, "nested too deeply"),
    "not JSON": edits_case("{not json", "not valid JSON"),
    "empty file": edits_case("", "not valid JSON"),
    "truncated": edits_case(edit_text()[:-5], "not valid JSON"),
    "not UTF-8": edits_case(b'{"version": 1, "mode": "s\xe9quential", "edits": []}', "UTF-8"),
    "binary": edits_case(bytes(range(256)), "edits.json"),
    "over 64 MiB": edits_case(b" " * (64 * 2**20 + 1), "too large"),
    "edit file missing": Case(render("--edits", "{d}/missing.json"), "not found"),
    "edit file is a folder": Case(render("--edits", "{d}/edits.json"), "folder",
                                  {"edits.json": DIR}),
    "edit file is a FIFO": Case(render("--edits", "{d}/edits.json"), "regular file",
                                {"edits.json": FIFO}),
    # --------------------------------------------------------------------- paths
    "output gif": Case(render(out="out.gif"), ".png"),
    "output without suffix": Case(render(out="out"), ".png"),
    "output is the folder": Case(["render", SPHERE, *FAST, "-o", "{d}"],
                                 "is a folder; give a file name such as {d}/render.png"),
    # (It suggested render.png, not the demo's own name.)
    "demo output is the folder": Case(["demo", "-o", "{d}"], "such as {d}/demo.png"),
    "output is a folder named .png": Case(render(out="sub.png"), "folder", {"sub.png": DIR}),
    "output folder missing": Case(render(out="missing/out.png"), "does not exist"),
    "output folder is a file": Case(render(out="out.png/x.png"), "not a folder"),
    "output in unwritable folder": Case(["render", SPHERE, *FAST, "-o", "/proc/out.png"],
                                        "/proc/out.png"),
    "output read-only file": Case(render(out="ro.png"), "read-only",
                                  {"ro.png": ReadOnly(PRECIOUS)}),
    "output is a FIFO": Case(render(out="fifo.png"), "not a regular file", {"fifo.png": FIFO}),
    "output is the edit file": Case(render("--edits", "{d}/e.png", out="e.png"), "input",
                                    {"e.png": edit_text()}),
    "output is a symlink to the edit file": Case(
        render("--edits", "{d}/e.png", out="link.png"), "input",
        {"e.png": edit_text(), "link.png": Link("e.png")}),
    "output is a hard link of the edit file": Case(
        render("--edits", "{d}/e.png", out="hard.png"), "input",
        {"e.png": edit_text(), "hard.png": Link("e.png", hard=True)}),
    "output is the scene (by its xml name)": Case(
        ["render", "{d}/scene.png", *FAST, "-o", "{d}/scene.png"], "input",
        {"scene.png": SPHERE_XML.read_text().replace(
            "meshes/uvsphere.ply", str(SPHERE_XML.parent / "meshes" / "uvsphere.ply"))}),
    "scene missing": Case(["render", "{d}/nowhere.xml", *FAST, "-o", "{d}/out.png"],
                          "not found"),
    "scene by unknown name": Case(["render", "no_such_scene", *FAST, "-o", "{d}/out.png"],
                                  "not found"),
    "scene is a folder": Case(["render", "{d}", *FAST, "-o", "{d}/out.png"], "folder"),
    "scene not XML": Case(["render", "{d}/bad.xml", *FAST, "-o", "{d}/out.png"],
                          "cannot load scene", {"bad.xml": "this is not xml"}),
    "scene binary": Case(["render", "{d}/bad.xml", *FAST, "-o", "{d}/out.png"],
                         "scene", {"bad.xml": bytes(range(256))}),
    # -------------------------------------------------------- degenerate scenes
    "light direction zero": Case(render("-D", "light=0,0,0"), "direction"),
    "light direction nan": Case(render("-D", "light=nan,0,0"), "direction"),
    "light strength zero": Case(render("-D", "irradiance=0"), "check the light"),
    # Every triangle of the mesh at one point: no light to blame (it used to say so).
    "a mesh of no area": Case(
        ["render", "{d}/flat.xml", *FAST, "-o", "{d}/out.png"], "the camera sees no object",
        {"flat.xml": SPHERE_XML.read_text().replace("meshes/uvsphere.ply", "point.ply"),
         "point.ply": "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                      "property float y\nproperty float z\nelement face 1\n"
                      "property list uchar int vertex_indices\nend_header\n"
                      "0 0 0\n0 0 0\n0 0 0\n3 0 1 2\n"}),
    "light strength negative": Case(render("-D", "irradiance=-1"), "irradiance must be"),
    # A value Mitsuba refuses: the message names the parameter as given, not only Mitsuba's.
    "exponent negative": Case(render("-D", "n=-5"), "from the scene parameter n=-5"),
    "field of view zero": Case(render("-D", "fov=0"), "from the scene parameter fov=0"),
    "light direction of two numbers": Case(render("-D", "light=1,2"), "given: light=1,2"),
    "scene parameter not a number": Case(render("-D", "ks=banana"), "cannot load scene"),
    "unknown variant": Case(render("--variant", "nonsense"), "variant"),
    "unknown shape": Case(render("--shape", "teapot"), "teapot"),
}

# A scene with a bitmap texture: the output may not overwrite the texture it reads.
_TEXTURED = """<scene version="3.0.0">
    <integrator type="direct"/>
    <sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/>
        <integer name="height" value="8"/></film></sensor>
    <shape type="ply"><string name="filename" value="{ply}"/>
        <bsdf type="shadeedit"/></shape>
    <shape type="rectangle"><bsdf type="diffuse"><texture type="bitmap" name="reflectance">
        <string name="filename" value="tex.png"/></texture></bsdf></shape>
    <emitter type="constant"/>
</scene>
"""


def _texture_case() -> Case:
    ply = SPHERE_XML.parent / "meshes" / "uvsphere.ply"
    png = (np.zeros((2, 2, 3)) + 0.5).astype(np.float32)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        tex = Path(d) / "tex.png"
        mi.util.write_bitmap(str(tex), png, write_async=False)
        data = tex.read_bytes()
    return Case(["render", "{d}/textured.xml", *FAST, "-o", "{d}/tex.png"], "input",
                {"textured.xml": _TEXTURED.format(ply=ply), "tex.png": data})


CLI_CASES["output is a scene's texture"] = _texture_case()


# ------------------------------------------------------------------- helpers
def _make(folder: Path, files: dict) -> None:
    (folder / "out.png").write_bytes(PRECIOUS)
    for name, content in files.items():
        p = folder / name
        if content == DIR:
            p.mkdir()
        elif content == FIFO:
            os.mkfifo(p)
        elif isinstance(content, Link):
            if content.hard:
                os.link(folder / content.target, p)
            else:
                p.symlink_to(content.target)
        elif isinstance(content, ReadOnly):
            p.write_bytes(content.data)
            p.chmod(0o444)
        elif isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")


def snapshot(*folders: Path) -> dict[str, str]:
    """Path -> sha256 (or the kind, for folders, links and FIFOs) of everything below."""
    out = {}
    for folder in folders:
        for p in sorted(folder.rglob("*")):
            mode = p.lstat().st_mode
            if stat.S_ISLNK(mode):
                out[str(p)] = "link -> " + os.readlink(p)
            elif stat.S_ISREG(mode):
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest() + oct(mode)
            else:
                out[str(p)] = oct(mode)
    return out


def run_main(argv: list[str], capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's errors
        code = e.code
    return code, capsys.readouterr().err


def assert_one_line(code, err: str, words: str) -> str:
    lines = err.strip("\n").split("\n")
    assert code == 2, (code, err)
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith("shadeedit: error: "), err
    assert words in lines[0], (words, lines[0])
    return lines[0]


@pytest.mark.parametrize("case", list(CLI_CASES), ids=list(CLI_CASES))
def test_cli_bad_input(tmp_path, capsys, case):
    c = CLI_CASES[case]
    _make(tmp_path, c.files)
    before = snapshot(tmp_path, ROOT / "scenes")
    argv = [a.replace("{d}", str(tmp_path)) for a in c.argv]
    code, err = run_main(argv, capsys)
    assert_one_line(code, err, c.words.replace("{d}", str(tmp_path)))
    assert snapshot(tmp_path, ROOT / "scenes") == before
    assert not [p for p in tmp_path.rglob(".shadeedit-*")]


@pytest.mark.parametrize("case", ["spp 2**32", "radius 309 digits", "nested 100000 deep",
                                  "light direction zero", "output is the edit file"])
def test_cli_bad_input_in_a_subprocess(tmp_path, case):
    """The same promise from the real command line (a fresh interpreter)."""
    c = CLI_CASES[case]
    _make(tmp_path, c.files)
    before = snapshot(tmp_path)
    argv = [a.replace("{d}", str(tmp_path)) for a in c.argv]
    r = subprocess.run([sys.executable, "-m", "mi_shadeedit.cli", *argv], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path)
    assert_one_line(r.returncode, r.stderr, c.words)
    assert r.stdout == ""
    assert snapshot(tmp_path) == before


# ----------------------------------------------------------------- what works
@pytest.mark.parametrize("name", ["OUT.PNG", "out.Exr", "out.JPEG", "out.jpg"])
def test_upper_case_suffixes_are_written(tmp_path, capsys, name):
    out = tmp_path / name
    assert main(["render", SPHERE, *FAST, "-o", str(out)]) == 0
    image = np.array(mi.Bitmap(str(out)))
    assert image.shape[:2] == (16, 16)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_output_through_a_symlink_replaces_its_target(tmp_path, capsys):
    target = tmp_path / "real.png"
    target.write_bytes(PRECIOUS)
    (tmp_path / "link.png").symlink_to("real.png")
    assert main(["render", SPHERE, *FAST, "-o", str(tmp_path / "link.png")]) == 0
    assert (tmp_path / "link.png").is_symlink()
    assert target.read_bytes()[:4] == b"\x89PNG"


def test_bundled_scenes_from_any_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("sphere", "sphere.xml", "scenes/sphere.xml"):
        assert main(["render", name, *FAST, "--edits", "fig1_edits.json"]) == 0, name
        assert (tmp_path / "render.png").is_file()
    assert "1 edit" in capsys.readouterr().out


def test_help_has_no_rst_and_names_the_defaults(capsys):
    for argv in (["--help"], ["render", "--help"], ["demo", "--help"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 0
    text = capsys.readouterr().out
    assert "`" not in text
    assert "render.png" in text and "demo.png" in text


# ------------------------------------------------------------------ the API
def _session():
    return se.Session(SPHERE_XML, width=8, height=8)


API_CASES = {
    "number string": (lambda: values.number("0.5", "radius"), "not a string"),
    "number bool": (lambda: values.number(True, "radius"), "boolean"),
    "number numpy bool": (lambda: values.number(np.bool_(False), "radius"), "boolean"),
    "number None": (lambda: values.number(None, "radius"), "radius"),
    "number 309 digits": (lambda: values.number(int(BIG_INT), "radius"), "309-digit"),
    "number 309 digits, bounded": (lambda: values.number(int(BIG_INT), "r", hi=10), "<= 10"),
    "number 1e39": (lambda: values.number(1e39, "x"), "single precision"),
    "number nan": (lambda: values.number(float("nan"), "x"), "finite"),
    "number -inf": (lambda: values.number(float("-inf"), "x"), "finite"),
    "number below open bound": (lambda: values.number(-1, "drag radius", lo=0, lo_open=True),
                                "drag radius must be > 0, got -1"),
    "number 1e-50 is 0 in float32": (lambda: values.number(1e-50, "r", lo=0, lo_open=True),
                                     "single precision"),
    "number not integral": (lambda: values.number(2.5, "spp", integer=True), "integer"),
    "parse_number word": (lambda: values.parse_number("ten", "spp"), "number"),
    "parse_number empty": (lambda: values.parse_number("", "spp"), "number"),
    "parse_number hex": (lambda: values.parse_number("0x10", "spp"), "number"),
    "parse_number 1e999": (lambda: values.parse_number("1e999", "x"), "too large"),
    "point3 string": (lambda: values.point3("001", "source"), "string"),
    "point3 short": (lambda: values.point3([0, 1], "source"), "got 2"),
    "point3 2-D array": (lambda: values.point3(np.zeros((1, 3)), "source"), "shape"),
    "point3 1e39": (lambda: values.point3([0, 0, 1e39], "source"), "source[2]"),
    "point3 generator": (lambda: values.point3(iter([0, 0, 1]), "source"), "3 numbers"),
    "choice wrong": (lambda: values.choice("gauss", "kernel", ("wendland",)), "'wendland'"),
    "choice not a string": (lambda: values.choice(None, "kernel", ("wendland",)), "kernel"),
    "check_resolution 0": (lambda: fileio.check_resolution(0, 16), "width"),
    "check_resolution tall": (lambda: fileio.check_resolution(1, 64_000_000), "height"),
    "check_resolution pixels": (lambda: fileio.check_resolution(16384, 16384), "2**26"),
    "check_resolution float": (lambda: fileio.check_resolution(16.5, 16), "integer"),
    "render_passes spp 0": (lambda: rendering.render_passes(None, None, 0), "spp"),
    "render_passes seed -1": (lambda: rendering.render_passes(None, None, 4, seed=-1), "seed"),
    "Session.render spp 0": (lambda: _session().render(spp=0), "spp"),
    "Session.render spp True": (lambda: _session().render(spp=True), "spp"),
    "Session.render spp 2**32": (lambda: _session().render(spp=2**32), "spp"),
    "Session.render seed -1": (lambda: _session().render(spp=1, seed=-1), "seed"),
    "Session.render seed 1.5": (lambda: _session().render(spp=1, seed=1.5), "seed"),
}


@pytest.mark.parametrize("case", list(API_CASES), ids=list(API_CASES))
def test_api_bad_input(case):
    call, words = API_CASES[case]
    with pytest.raises(se.ShadeEditError) as e:
        call()
    msg = str(e.value)
    assert "\n" not in msg and words in msg, msg


def test_read_json_paths(tmp_path):
    cases = {
        "missing.json": (None, "not found"),
        "dir.json": (DIR, "folder"),
        "fifo.json": (FIFO, "regular file"),
        "big.json": (b"[" + b"0," * (33 * 2**20) + b"0]", "too large"),
        "deep.json": (DEEP, "nested too deeply"),
        "nan.json": ("[NaN]", "NaN"),
        "huge.json": ("[1e999]", "1e999"),
        "latin1.json": (b'["\xe9"]', "UTF-8"),
    }
    _make(tmp_path, {k: v for k, (v, _) in cases.items() if v is not None})
    for name, (_, words) in cases.items():
        with pytest.raises(se.ShadeEditError) as e:
            values.read_json(tmp_path / name, "edit file")
        msg = str(e.value)
        assert "\n" not in msg and words in msg and name in msg, msg
    # Strings may hold brackets; 64 levels are fine; a BOM is tolerated.
    (tmp_path / "ok.json").write_text('\ufeff{"a": ["[[[[", ' + "[" * 62 + "]" * 62 + "]}")
    assert values.read_json(tmp_path / "ok.json")["a"][0] == "[[[["


def test_check_output_leaves_nothing_behind(tmp_path):
    edits = tmp_path / "e.png"
    edits.write_bytes(PRECIOUS)
    before = snapshot(tmp_path)
    for bad in (tmp_path / "x.gif", tmp_path, tmp_path / "no" / "x.png"):
        with pytest.raises(se.ShadeEditError):
            fileio.check_output(bad)
    with pytest.raises(se.ShadeEditError, match="input"):
        fileio.check_output(edits, inputs=[edits])
    assert fileio.check_output(tmp_path / "X.PNG") == tmp_path / "X.PNG"
    assert snapshot(tmp_path) == before


def test_atomic_output_cleans_up_on_error(tmp_path):
    out = tmp_path / "out.png"
    out.write_bytes(PRECIOUS)
    with pytest.raises(RuntimeError), fileio.atomic_output(out) as tmp:
        assert tmp.endswith(".png")
        Path(tmp).write_bytes(b"partial")
        raise RuntimeError("writer failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]
    assert out.read_bytes() == PRECIOUS


@pytest.mark.parametrize("params, word", [
    ({"light": "0,0,0"}, "direction"),
    ({"light": "nan,0,0"}, "direction"),
    ({"irradiance": -1}, "irradiance must be finite and >= 0"),
])
def test_a_session_refuses_the_lights_the_command_line_refuses(params, word):
    # In Python these rendered a black image (a zero direction) or negative pixels.
    with pytest.raises(se.ShadeEditError, match=word):
        se.Session("sphere", width=8, height=8, **params)


def test_a_light_of_zero_strength_still_loads():
    # Zero is a light turned off, not a mistake: the session loads and renders black.
    image = se.Session("sphere", width=8, height=8, irradiance=0).render(spp=1)
    assert np.isfinite(image).all() and not image.any()
