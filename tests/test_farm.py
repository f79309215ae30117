"""A shot rendered on a Dask cluster: the same files, bit for bit, as one process renders.

One small deforming mesh (an icosphere stretched and moved frame by frame) with one drag,
24x24 pixels at 2 spp, written as EXR so floats compare exactly. The reference is
``shadeedit render-sequence`` in a process of its own, as a user runs it: a process holding
one scene, as each worker does (Mitsuba compiles its virtual calls over the instances alive in
the process, so a process holding several scenes, such as this one, may differ in the last
bits). A worker killed while frames are in flight costs nothing: its frames are rendered
elsewhere, and the temporary file it was writing is removed.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys

import meshscene as ms
import numpy as np
import pytest

import mi_shadeedit as se  # before drjit/mitsuba: it picks Dr.Jit's LLVM

pytest.importorskip("distributed")

import mitsuba as mi  # noqa: E402

from mi_shadeedit import fileio  # noqa: E402
from mi_shadeedit.animation.farm import render_on_cluster  # noqa: E402
from mi_shadeedit.animation.spec import ShotSpec  # noqa: E402
from mi_shadeedit.errors import ShadeEditError  # noqa: E402
from mi_shadeedit.geometry.generate import icosphere  # noqa: E402
from mi_shadeedit.geometry.meshio import write_ply  # noqa: E402

FRAMES = 6
SIZE = 24
SPP = 2
SEED = 3


@pytest.fixture(scope="module")
def spec(tmp_path_factory) -> ShotSpec:
    folder = tmp_path_factory.mktemp("shot")
    p, f, _ = icosphere(1)  # small: each worker locates the edit on every pose first
    for i in range(FRAMES):  # stretched along x, squashed along z, drifting right
        s = 1.0 + 0.05 * i
        write_ply(folder / f"frame_{i:04d}.ply", p * (s, 1.0, 1.0 / s) + (0.03 * i, 0, 0), f,
                  None)
    xml = ms.write_scene(folder, folder / "frame_0000.ply", name="ball", size=SIZE)
    session = se.Session(xml)
    session.drag_pixels((0.58 * SIZE, 0.42 * SIZE), (0.7 * SIZE, 0.33 * SIZE), radius=0.6)
    session.save_edits(folder / "edits.json")
    return ShotSpec(scene=str(xml), edits=str(folder / "edits.json"),
                    meshes=((None, str(folder / "frame_####.ply")),))


@pytest.fixture(scope="module")
def reference(spec, tmp_path_factory) -> dict[int, np.ndarray]:
    """Every frame rendered by ``shadeedit render-sequence`` in one process of its own."""
    out = tmp_path_factory.mktemp("one-process")
    r = subprocess.run([sys.executable, "-m", "mi_shadeedit.cli", "render-sequence", spec.scene,
                        "--meshes", spec.meshes[0][1], "--edits", spec.edits,
                        "--spp", str(SPP), "--seed", str(SEED),
                        "-o", str(out / "frame_####.exr")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return {f: load(out / f"frame_{f:04d}.exr") for f in range(FRAMES)}


def temp_files(folder) -> list[str]:
    return sorted(n for n in os.listdir(folder) if n.startswith(fileio.TEMP_PREFIX))


def load(path) -> np.ndarray:
    return np.array(mi.Bitmap(str(path)))


@pytest.fixture(scope="module")
def killed_run(spec, tmp_path_factory):
    """The shot on a local cluster of 2 workers, one of them killed after the first frame.

    The killed worker is made to look as if it died writing a frame: a temporary file named
    for its pid is left in the output folder, as :func:`fileio.atomic_output` would leave it.
    """
    out = tmp_path_factory.mktemp("out")
    seen = {}

    def kill_one(client, frame):
        if seen:
            return
        busy = {w: keys for w, keys in client.processing().items() if keys}
        victim = sorted(busy)[0]
        pid = client.run(os.getpid, workers=[victim])[victim]
        stale = out / f"{fileio.TEMP_PREFIX}{fileio._host_tag()}-{pid}-abcd1234.exr"
        stale.write_bytes(b"half an EXR")
        os.kill(pid, signal.SIGKILL)
        seen.update(pid=pid, frame=frame, in_flight=len(busy[victim]), stale=stale.name)

    env = dict(os.environ)
    result = render_on_cluster(spec, str(out / "frame_####.exr"), spp=SPP, seed=SEED,
                               progress=False, workers=2, _on_frame=kill_one)
    seen["env_kept"] = dict(os.environ) == env  # the nannies' OMP_NUM_THREADS=1 ... put back
    return result, out, seen


def test_a_local_cluster_renders_every_frame_as_this_process_does(killed_run, reference):
    result, out, _ = killed_run
    assert sorted(result.rendered) == list(range(FRAMES)) and result.skipped == []
    for f in range(FRAMES):
        image = load(out / f"frame_{f:04d}.exr")
        assert image.dtype == np.float32 and image.shape == (SIZE, SIZE, 3)
        assert np.array_equal(image, reference[f]), f"frame {f} differs"
    assert reference[0].max() > 0 and not np.array_equal(reference[0], reference[FRAMES - 1])


def test_a_killed_worker_costs_nothing_and_leaves_no_temporary_file(killed_run):
    result, out, seen = killed_run
    assert seen["in_flight"] >= 1  # the worker was killed with frames on it
    assert not fileio._alive(seen["pid"])
    for f in range(FRAMES):
        assert load(out / f"frame_{f:04d}.exr").shape == (SIZE, SIZE, 3)
    assert temp_files(out) == []  # its stale temporary file too
    assert sorted(os.listdir(out)) == [f"frame_{f:04d}.exr" for f in range(FRAMES)]
    assert seen["env_kept"]


def test_a_rerun_renders_only_the_missing_frames(killed_run, spec, reference, tmp_path,
                                                 monkeypatch):
    _, out, _ = killed_run
    out = shutil.copytree(out, tmp_path / "out")
    pattern = str(out / "frame_####.exr")
    import distributed

    def no_cluster(*a, **k):
        raise AssertionError("nothing was left to render: no cluster should start")

    with monkeypatch.context() as m:
        m.setattr(distributed, "LocalCluster", no_cluster)
        again = render_on_cluster(spec, pattern, spp=SPP, seed=SEED, progress=False, workers=2)
    assert again.rendered == [] and again.skipped == list(range(FRAMES))
    (out / "frame_0001.exr").unlink()
    (out / "frame_0004.exr").unlink()
    before = (out / "frame_0000.exr").stat().st_mtime_ns
    third = render_on_cluster(spec, pattern, spp=SPP, seed=SEED, progress=False, workers=1)
    assert third.rendered == [1, 4] and third.skipped == [0, 2, 3, 5]
    assert (out / "frame_0000.exr").stat().st_mtime_ns == before
    for f in (1, 4):
        assert np.array_equal(load(out / f"frame_{f:04d}.exr"), reference[f])
    assert temp_files(out) == []


def test_an_unreachable_scheduler_is_one_line(spec, tmp_path):
    with pytest.raises(ShadeEditError) as e:
        render_on_cluster(spec, str(tmp_path / "f_####.png"), progress=False,
                          address="tcp://127.0.0.1:1")
    message = str(e.value)
    assert message.startswith("cannot reach the Dask scheduler at tcp://127.0.0.1:1: ")
    assert "\n" not in message
    assert not os.listdir(tmp_path)


def test_frames_outside_the_sequence_fail_before_any_worker_starts(spec, tmp_path,
                                                                   monkeypatch):
    import distributed

    def no_cluster(*a, **k):
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)
    monkeypatch.setattr(distributed, "Client", no_cluster)
    with pytest.raises(ShadeEditError, match=r"frame 9 is outside the mesh sequence") as e:
        render_on_cluster(spec, str(tmp_path / "f_####.png"), frames=[0, 9], progress=False,
                          workers=2)
    assert "\n" not in str(e.value)
    with pytest.raises(ShadeEditError, match="not both"):
        render_on_cluster(spec, str(tmp_path / "f_####.png"), workers=2,
                          address="tcp://127.0.0.1:1")
    with pytest.raises(ShadeEditError, match="must end in"):
        render_on_cluster(spec, str(tmp_path / "f_####.tif"), workers=2)
