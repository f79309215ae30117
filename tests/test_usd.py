"""A shot's edited mesh as USD, mesh files per frame (animation.usd), and a preview (.preview).

The shot: a lumpy sphere (162 vertices) that grows, stretches and moves over five frames, with
one drag on its highlight made at rest and carried to every pose. What is checked:

- the USD file, read back with ``pxr``: at each frame's time code its points are that frame's
  pose (object space, float32) and its normals are the edited normals of the posed frame,
  the very numbers :func:`export_frames` writes (read back with trimesh: every USD vertex is
  among the PLY's vertices, with the same normal; the PLY has more, where faces are cut into
  their lattice's sub-triangles). The edit must show: somewhere the normals differ from the
  pose's unedited ones (Mitsuba's own vertex normals of the pose);
- bad input is a one-line ShadeEditError and writes nothing;
- previews: a GIF with one frame per image (PNG or EXR frames give the same GIF: EXR is
  tonemapped as the PNG writer does) and an MP4 with as many frames.
"""

from __future__ import annotations

import sys
import types

import meshscene as ms
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

import mi_shadeedit as se
from mi_shadeedit.animation import MeshSequence, Shot
from mi_shadeedit.animation.preview import write_preview
from mi_shadeedit.animation.usd import bake_usd, export_frames
from mi_shadeedit.bake import mesh_data
from mi_shadeedit.bsdf import NORMAL_ATTRIBUTE
from mi_shadeedit.fileio import write_image
from mi_shadeedit.geometry.generate import lumpy_sphere
from mi_shadeedit.geometry.meshio import write_ply

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom  # noqa: E402

FRAMES = 5
TO_WORLD = '<scale value="0.9"/><translate value="0.05, 0, 0"/>'
SIZE = 64


def _poses(positions: np.ndarray) -> np.ndarray:
    """(FRAMES, V, 3): frame 0 the mesh itself, then stretched unevenly and moved."""
    return np.stack([positions * (1 + 0.05 * k * np.array([1.0, 0.5, -0.3]))
                     + np.array([0.03, 0.0, 0.02]) * k for k in range(FRAMES)])


class Case(types.SimpleNamespace):
    pass


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    folder = tmp_path_factory.mktemp("usd")
    positions, faces, _ = lumpy_sphere(2)
    poses = _poses(positions)
    write_ply(folder / "body.ply", poses[0], faces, None)
    xml = ms.write_scene(folder, folder / "body.ply", name="body", size=SIZE, to_world=TO_WORLD)
    session = se.Session(xml)
    image = session.render(spp=1)[..., 0]
    y, x = np.unravel_index(np.argmax(image), image.shape)  # the highlight
    session.drag_pixels((int(x), int(y)), (int(x) + 10, int(y) + 8))
    shot = Shot(session, MeshSequence.from_arrays(poses, faces))
    return Case(folder=folder, session=session, shot=shot, poses=poses, faces=faces)


def _ply(path):
    """Positions and normals of a PLY, as trimesh reads the file (no processing)."""
    mesh = trimesh.load(path, process=False)
    raw = mesh.metadata["_ply_raw"]["vertex"]["data"]
    normals = np.stack([raw["nx"], raw["ny"], raw["nz"]], axis=-1).astype(np.float64)
    return np.asarray(mesh.vertices, np.float64), normals


def _unedited_normals(session, shot, frame):
    """Mitsuba's own vertex normals of the pose at ``frame`` (object space)."""
    shot.show(frame)
    m = session.editable()
    prefix = m.key_normal[: -len(NORMAL_ATTRIBUTE)]
    world = np.array(session.params[f"{prefix}vertex_normals"], np.float64).reshape(-1, 3)
    n = world @ m.to_world[:3, :3]
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _at_rest(case):
    m = case.session.editable()
    return case.shot.frame is None and not m.posed


# ---------------------------------------------------------------------------- USD
def test_usd_points_and_normals_are_each_frames_pose_and_edit(case):
    path = bake_usd(case.shot, case.folder / "body.usda", progress=False)
    assert path == case.folder / "body.usda"
    assert _at_rest(case)
    plys = export_frames(case.shot, case.folder / "ply" / "body_####.ply", progress=False)
    assert [p.name for p in plys] == [f"body_{k:04d}.ply" for k in range(FRAMES)]
    assert _at_rest(case)

    stage = Usd.Stage.Open(str(path))
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == FRAMES - 1
    assert stage.GetTimeCodesPerSecond() == 24
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/body"))
    assert mesh and stage.GetDefaultPrim().GetPath() == "/World"
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [3] * len(case.faces)
    assert np.array_equal(np.array(mesh.GetFaceVertexIndicesAttr().Get()),
                          case.faces.ravel())
    assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
    assert mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    assert mesh.GetPointsAttr().GetTimeSamples() == list(range(FRAMES))
    assert mesh.GetNormalsAttr().GetTimeSamples() == list(range(FRAMES))
    m = case.session.editable()
    world = np.array(mesh.ComputeLocalToWorldTransform(0), np.float64)
    np.testing.assert_allclose(world.T, m.to_world, atol=1e-7)  # USD: row vectors

    usd_normals = []
    for k in range(FRAMES):
        p = np.array(mesh.GetPointsAttr().Get(k), np.float64)
        n = np.array(mesh.GetNormalsAttr().Get(k), np.float64)
        usd_normals.append(n)
        # The pose, in object space (float32 in the file).
        np.testing.assert_allclose(p, case.poses[k], rtol=0, atol=1e-6)
        lo, hi = np.array(mesh.GetExtentAttr().Get(k), np.float64)
        np.testing.assert_allclose(lo, p.min(axis=0), atol=1e-7)
        np.testing.assert_allclose(hi, p.max(axis=0), atol=1e-7)
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-6)
        # The posed frame's bake, read here directly ...
        case.shot.show(k)
        data = mesh_data(case.session)
        assert case.session.editable().posed  # mesh_data left the pose on show
        np.testing.assert_allclose(n, data.normals, rtol=0, atol=1e-6)
        np.testing.assert_allclose(p, data.positions, rtol=0, atol=1e-6)
        # ... and as export_frames wrote it: every USD vertex is a PLY vertex, same normal.
        ply_p, ply_n = _ply(plys[k])
        assert len(ply_p) > len(p)  # the lattice faces, cut into their sub-triangles
        found = cKDTree(ply_p).query_ball_point(p, 1e-6)
        assert all(found)
        worst = max(np.abs(ply_n[j] - n[i]).max() for i, js in enumerate(found) for j in js)
        assert worst < 1e-6
        # The edit shows: some normals are turned away from the pose's unedited ones.
        own = _unedited_normals(case.session, case.shot, k)
        angle = np.degrees(np.arccos(np.clip(np.sum(n * own, axis=1), -1, 1)))
        assert angle.max() > 10
        assert np.median(angle) < 0.1  # away from the drag, the pose's own normals
    case.shot.close()
    # The normals move with the pose (the stretch turns them), not only the points.
    assert np.abs(usd_normals[-1] - usd_normals[0]).max() > 0.01


@pytest.mark.parametrize("suffix", [".usdc", ".USD"])
def test_binary_usd_with_some_frames(case, suffix):
    path = bake_usd(case.shot, case.folder / f"some{suffix}", frames=[3, 1], progress=False)
    assert _at_rest(case)
    with open(path, "rb") as f:
        assert f.read(8) == b"PXR-USDC"  # crate
    stage = Usd.Stage.Open(str(path))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 3)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/body"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [1, 3]
    np.testing.assert_allclose(np.array(mesh.GetPointsAttr().Get(3)), case.poses[3], atol=1e-6)


def _sphere_shot(folder):
    """A shot of Mitsuba's analytic sphere: an editable shape that is not a mesh."""
    scene = ms.SCENE.replace('<string name="filename" value="{filename}"/>', "")
    path = folder / "ball.xml"
    path.write_text(scene.format(
        fov=32, origin="0, -4.5, 1.0", target="0, 0, 0", size=16, kind="sphere", name="ball",
        filename="", to_world="", light="1, 1.5, -1", exponent=30))
    return Shot(se.Session(path))


def test_bad_input_is_one_line_and_writes_nothing(case, tmp_path):
    shot = case.shot
    bad = [
        (lambda: bake_usd(shot, tmp_path / "a.obj"), "must end in .usd, .usda, .usdc"),
        (lambda: bake_usd(shot, tmp_path / "no" / "such" / "a.usd"), "folder does not exist"),
        (lambda: bake_usd(shot, tmp_path / "a.usd", shape="nobody"), "no editable shape"),
        (lambda: bake_usd(shot, tmp_path / "a.usd", frames=[7]), "frame 7"),
        (lambda: bake_usd(shot, tmp_path / "a.usd", frames=[]), "frames is empty"),
        (lambda: bake_usd(shot, tmp_path), "is a folder"),
        (lambda: bake_usd(None, tmp_path / "a.usd"), "shot must be a Shot"),
        (lambda: bake_usd(_sphere_shot(tmp_path), tmp_path / "a.usd"), "only meshes bake"),
        (lambda: export_frames(shot, tmp_path / "body.ply"), "no frame number"),
        (lambda: export_frames(shot, tmp_path / "body_##.stl"), "must end in .ply"),
    ]
    before = sorted(p.name for p in tmp_path.iterdir())
    for call, message in bad:
        with pytest.raises(se.ShadeEditError) as err:
            call()
        text = str(err.value)
        assert message in text and "\n" not in text, text
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "ball.xml") == before
    assert _at_rest(case)


# ------------------------------------------------------------------------ previews
@pytest.fixture(scope="module")
def rendered(case, tmp_path_factory):
    """Frames 0, 2, 4 of the shot rendered to PNG and to EXR (the same pixels)."""
    folder = tmp_path_factory.mktemp("frames")
    pngs, exrs = [], []
    for k in (0, 2, 4):
        image = case.shot.render(k, spp=1)
        pngs.append(folder / f"f_{k:02d}.png")
        exrs.append(folder / f"f_{k:02d}.exr")
        write_image(pngs[-1], image)
        write_image(exrs[-1], image)
    case.shot.close()
    return Case(folder=folder, pngs=pngs, exrs=exrs)


def test_gif_preview_has_a_frame_per_image_and_exr_is_tonemapped_as_png(rendered):
    import imageio.v3 as iio

    a = write_preview(rendered.pngs, rendered.folder / "a.gif", fps=10)
    b = write_preview({4: rendered.exrs[2], 0: rendered.exrs[0], 2: rendered.exrs[1]},
                      rendered.folder / "b.GIF")
    c = write_preview(str(rendered.folder / "f_##.png"), rendered.folder / "c.gif")
    frames_a, frames_b = iio.imread(a, index=None), iio.imread(b, index=None)
    assert frames_a.shape[:3] == (3, SIZE, SIZE)
    assert np.array_equal(frames_a, frames_b)
    assert np.array_equal(iio.imread(c, index=None), frames_a)
    png = iio.imread(rendered.pngs[1])[..., :3].astype(int)
    assert np.abs(frames_a[1][..., :3].astype(int) - png).mean() < 3  # 256 colours


def test_mp4_preview_has_a_frame_per_image(rendered, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as iio2
    import imageio.v3 as iio

    path = write_preview(rendered.pngs, tmp_path / "a.mp4", fps=12)
    with iio2.get_reader(path, format="FFMPEG") as reader:
        assert reader.count_frames() == 3
        first = reader.get_data(0)
    assert first.shape == (SIZE, SIZE, 3)
    png = iio.imread(rendered.pngs[0])[..., :3].astype(int)
    assert np.abs(first.astype(int) - png).mean() < 4  # H.264
    # Odd sizes are padded to even ones (4:2:0).
    odd = []
    for k in range(4):
        odd.append(tmp_path / f"odd_{k}.png")
        iio.imwrite(odd[-1], np.full((31, 33, 3), 60 * k, np.uint8))
    path = write_preview(odd, tmp_path / "odd.mp4")
    with iio2.get_reader(path, format="FFMPEG") as reader:
        assert reader.count_frames() == 4
        assert reader.get_data(0).shape == (32, 34, 3)


def test_bad_previews_are_one_line(rendered, tmp_path, monkeypatch):
    import imageio.v3 as iio

    small = tmp_path / "small.png"
    iio.imwrite(small, np.zeros((8, 8, 3), np.uint8))
    pngs = rendered.pngs
    bad = [
        (lambda: write_preview([], tmp_path / "a.gif"), "frame_files is empty"),
        (lambda: write_preview([pngs[0], small], tmp_path / "a.gif"), "every frame needs the"),
        (lambda: write_preview([tmp_path / "gone.png"], tmp_path / "a.gif"), "not found"),
        (lambda: write_preview(pngs, tmp_path / "a.avi"), "must end in .gif, .mp4"),
        (lambda: write_preview(pngs, tmp_path / "no" / "a.gif"), "folder does not exist"),
        (lambda: write_preview(pngs, tmp_path / "a.gif", fps=0), "fps"),
        (lambda: write_preview(str(tmp_path / "none_###.png"), tmp_path / "a.gif"),
         "no frame image matches"),
    ]
    for call, message in bad:
        with pytest.raises(se.ShadeEditError) as err:
            call()
        text = str(err.value)
        assert message in text and "\n" not in text, text
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    with pytest.raises(se.ShadeEditError, match="imageio-ffmpeg") as err:
        write_preview(pngs, tmp_path / "a.mp4")
    assert "\n" not in str(err.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.png"]
