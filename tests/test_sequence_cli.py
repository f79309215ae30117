"""`shadeedit render-sequence`: numbered frames, resume, previews, USD, and one-line errors."""

from __future__ import annotations

import json

import meshscene as ms
import mitsuba as mi
import numpy as np
import pytest

import mi_shadeedit as se
from mi_shadeedit.animation import MeshSequence, Shot
from mi_shadeedit.cli import main
from mi_shadeedit.geometry.generate import waving_figure, write_sequence

FRAMES = 6


@pytest.fixture
def figure(tmp_path):
    """A small animated scene in tmp_path: 6 frames of the waving figure, one keyed drag."""
    p, f, _ = waving_figure(FRAMES, subdivisions=2)
    write_sequence(tmp_path, p, f, pattern="body_{frame:04d}.ply")
    scene = ms.write_scene(tmp_path, tmp_path / "body_0000.ply", name="body", size=24,
                           origin=(0.3, -4.5, 0.6), target=(0.3, 0, 0.1), fov=30)
    s = se.Session(scene)
    s.drag((0.50, -0.09, 0.46), (0.36, -0.12, 0.36))
    s.key(0, radius=0.4)
    s.key(5, radius=0.6)
    s.save_edits(tmp_path / "edits.json")
    return tmp_path, scene


def _args(folder, scene, *more):
    return ["render-sequence", str(scene), "--meshes", str(folder / "body_####.ply"),
            "--edits", str(folder / "edits.json"), "--spp", "1", *more]


def test_frames_are_written_resumed_and_match_the_api(figure, capsys):
    folder, scene = figure
    out = folder / "out" / "f_####.exr"
    assert main(_args(folder, scene, "-o", str(out), "--orbit", "30")) == 0
    files = sorted((folder / "out").iterdir())
    assert [f.name for f in files] == [f"f_{k:04d}.exr" for k in range(FRAMES)]
    s = se.Session(scene)
    s.load_edits(folder / "edits.json")
    from mi_shadeedit.animation import CameraPath

    shot = Shot(s, MeshSequence.from_pattern(str(folder / "body_####.ply")),
                camera=CameraPath.turntable(30))
    for k in (0, 3, 5):  # frame k renders with seed k: the same in any process
        assert np.abs(np.array(mi.Bitmap(str(files[k]))) - shot.render(k, spp=1)).max() <= 1e-5
    assert "6 frames rendered" in capsys.readouterr().out
    stamps = {f.name: f.stat().st_mtime_ns for f in files}
    files[1].unlink()
    files[4].unlink()
    assert main(_args(folder, scene, "-o", str(out), "--orbit", "30")) == 0
    assert "2 frames rendered, 4 already there" in capsys.readouterr().out
    again = {f.name: f.stat().st_mtime_ns for f in sorted((folder / "out").iterdir())}
    assert {k for k in again if again[k] != stamps.get(k)} == {"f_0001.exr", "f_0004.exr"}
    assert main(_args(folder, scene, "-o", str(out), "--no-resume", "--frames", "2:3")) == 0
    assert "2 frames rendered, 0 already there" in capsys.readouterr().out
    assert not [f for f in (folder / "out").iterdir() if f.name.startswith(".")]


def test_preview_and_usd_come_with_the_frames(figure, capsys):
    folder, scene = figure
    assert main(_args(folder, scene, "-o", str(folder / "png" / "f_##.png"),
                      "--preview", str(folder / "shot.gif"), "--usd",
                      str(folder / "shot.usda"), "--export",
                      str(folder / "baked" / "body_##.ply"))) == 0
    assert len(list((folder / "baked").glob("body_*.ply"))) == FRAMES
    import imageio.v3 as iio
    from pxr import Usd, UsdGeom

    assert iio.imread(folder / "shot.gif", index=None).shape[0] == FRAMES
    stage = Usd.Stage.Open(str(folder / "shot.usda"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/body"))
    assert len(mesh.GetPointsAttr().GetTimeSamples()) == FRAMES
    out = capsys.readouterr().out
    assert "shot.gif (6 frames" in out and "shot.usda (6 time samples)" in out
    assert "(6 mesh files)" in out


@pytest.mark.parametrize("where", [(), ("--workers", "2")], ids=["here", "cluster"])
def test_ctrl_c_keeps_the_finished_frames(figure, where):
    """One line and exit 130; on a cluster too, whose workers are killed rather than waited
    for (their frames are atomic: no temporary file may stay)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    folder, scene = figure
    out = folder / "slow"
    cmd = [sys.executable, "-m", "mi_shadeedit.cli", *_args(folder, scene, "-o",
                                                            str(out / "f_####.exr"), *where)]
    cmd[cmd.index("--spp") + 1] = "512"
    def default_sigint():  # as a shell starts it (see conftest._sigint_as_python_has_it)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=default_sigint)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(out.glob("f_*.exr")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    finished = sorted(out.glob("f_*.exr"))
    assert proc.returncode == 130, err
    assert f"interrupted; {len(finished)} finished frame" in err and "resume" in err, err
    assert 1 <= len(finished) < FRAMES
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    for f in finished:
        assert np.array(mi.Bitmap(str(f))).shape == (24, 24, 3)


def test_a_run_stopped_before_its_first_frame_leaves_no_folder(figure, monkeypatch):
    from mi_shadeedit.animation.output import render_sequence

    folder, scene = figure
    s = se.Session(scene)
    s.load_edits(folder / "edits.json")
    shot = Shot(s, MeshSequence.from_pattern(str(folder / "body_####.ply")))

    def stopped(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(shot, "render", stopped)
    with pytest.raises(KeyboardInterrupt):
        render_sequence(shot, folder / "new" / "deeper" / "f_####.png", progress=False)
    assert not (folder / "new").exists()  # both folders it made are gone
    # A folder that held something before, or got a frame, stays.
    (folder / "kept").mkdir()
    with pytest.raises(KeyboardInterrupt):
        render_sequence(shot, folder / "kept" / "f_####.png", progress=False)
    assert (folder / "kept").is_dir()
    monkeypatch.undo()
    shot = Shot(s, MeshSequence.from_pattern(str(folder / "body_####.ply")))
    render_sequence(shot, folder / "made" / "f_####.png", frames=[0], spp=1, progress=False)
    assert [p.name for p in (folder / "made").iterdir()] == ["f_0000.png"]


@pytest.mark.parametrize("option, module, words", [
    ("--preview", "imageio", "needs the imageio package"),
    ("--usd", "pxr", "needs the usd-core package"),
])
def test_a_missing_optional_package_is_said_before_any_frame(figure, capsys, monkeypatch,
                                                              option, module, words):
    import sys

    folder, scene = figure
    monkeypatch.setitem(sys.modules, module, None)  # import fails, as when not installed
    out = folder / "never" / "f_####.png"
    extra = str(folder / ("shot.gif" if option == "--preview" else "shot.usda"))
    assert main(_args(folder, scene, "-o", str(out), option, extra)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and "pip install" in err[0], err
    assert not (folder / "never").exists()  # no frame rendered, no folder made


def test_frame_ranges():
    from mi_shadeedit.animation.command import parse_frames

    assert parse_frames("0:23:2") == list(range(0, 24, 2))
    assert parse_frames("3:5") == [3, 4, 5] and parse_frames("7") == [7]
    assert parse_frames("-2:1") == [-2, -1, 0, 1]
    for bad in ("5:2", "1:2:0", "a", "1:", ":3", "1:2:3:4"):
        with pytest.raises(se.ShadeEditError, match="--frames"):
            parse_frames(bad)


def _one_line_exit_2(args, capsys, *words):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("shadeedit: error:"), err
    for w in words:
        assert w in err, err
    return err


def test_bad_input_is_one_line_and_exit_2(figure, capsys, tmp_path_factory):
    folder, scene = figure
    out = str(folder / "bad" / "f_####.png")
    # A frame range out of the sequence, and one that is backwards.
    _one_line_exit_2(_args(folder, scene, "-o", out, "--frames", "4:9"), capsys,
                     "frame 6", "outside the mesh sequence", "frames 0..5")
    _one_line_exit_2(_args(folder, scene, "-o", out, "--frames", "5:2"), capsys,
                     "comes before the first")
    _one_line_exit_2(_args(folder, scene, "-o", out, "--frames", "a:b"), capsys, "--frames")
    # An unreachable cluster; a cluster named twice.
    _one_line_exit_2(_args(folder, scene, "-o", out, "--address", "tcp://127.0.0.1:1"), capsys,
                     "cannot reach the Dask scheduler")
    _one_line_exit_2(_args(folder, scene, "-o", out, "--workers", "2", "--address",
                           "tcp://127.0.0.1:1"), capsys, "not both")
    # An output pattern without a frame number.
    _one_line_exit_2(_args(folder, scene, "-o", str(folder / "f.png")), capsys,
                     "no frame number")
    # Keys out of order, and duplicated, in the edit file.
    data = json.loads((folder / "edits.json").read_text())
    for track, word in (([[5, 0.4], [2, 0.6]], "before frame 5"),
                        ([[3, 0.4], [3, 0.6]], "repeats frame 3")):
        data["edits"][0]["keys"] = {"radius": track}
        (folder / "edits.json").write_text(json.dumps(data))
        _one_line_exit_2(_args(folder, scene, "-o", out), capsys, word)
    assert not (folder / "bad").exists() or not list((folder / "bad").iterdir())


def test_a_changed_or_missing_mesh_frame_is_one_line(figure, capsys):
    folder, scene = figure
    args = ["render-sequence", str(scene), "--meshes", str(folder / "body_####.ply"),
            "-o", str(folder / "x" / "f_####.png")]
    (folder / "body_0003.ply").unlink()
    _one_line_exit_2([*args, "--frames", "1:4"], capsys, "frame 3", "no mesh file")
    other, f2, _ = waving_figure(2, subdivisions=1)
    write_sequence(folder, other, f2, pattern="other_{frame:04d}.ply")
    (folder / "other_0001.ply").rename(folder / "body_0002.ply")  # another topology
    _one_line_exit_2([*args, "--frames", "0:2"], capsys, "body_0002.ply", "same topology")
    assert not (folder / "x").exists() or not list((folder / "x").iterdir())


def test_a_subset_of_frames_renders_as_the_whole_shot(figure):
    folder, scene = figure
    assert main(_args(folder, scene, "-o", str(folder / "all" / "f_####.exr"),
                      "--orbit", "90")) == 0
    assert main(_args(folder, scene, "-o", str(folder / "some" / "f_####.exr"),
                      "--orbit", "90", "--frames", "1:5:2")) == 0
    some = sorted((folder / "some").iterdir())
    assert [f.name for f in some] == ["f_0001.exr", "f_0003.exr", "f_0005.exr"]
    for f in some:  # the same camera (the turntable spans the sequence) and the same lookups
        # Bit for bit in every run but one full-suite run on a fresh clone (not pinned down):
        # asserted to float rounding.
        a = np.array(mi.Bitmap(str(f)))
        b = np.array(mi.Bitmap(str(folder / "all" / f.name)))
        assert np.abs(a - b).max() <= 1e-5, np.abs(a - b).max()


def test_a_relative_pattern_beside_the_scene_reaches_the_workers(figure, monkeypatch,
                                                                  tmp_path_factory):
    folder, scene = figure
    elsewhere = tmp_path_factory.mktemp("elsewhere")
    monkeypatch.chdir(elsewhere)  # the pattern names files beside the scene, not here
    args = ["render-sequence", str(scene), "--meshes", "body_####.ply", "--edits",
            str(folder / "edits.json"), "--spp", "1", "--frames", "0:1", "--workers", "1",
            "-o", "out/f_####.png"]
    assert main(args) == 0
    assert sorted(p.name for p in (elsewhere / "out").iterdir()) == ["f_0000.png", "f_0001.png"]
