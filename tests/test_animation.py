"""Edits that follow a moving mesh, edits keyed over time, camera paths (issue 15).

The moving mesh is the generated waving figure (a coarse capsule body whose arm bends by
linear-blend skinning, 642 vertices, 20 frames; the arm comes within 0.12 of the body). The
edit is made at the rest pose (frame 0) with its default radius, across the shoulder, where
the skinning bends the surface non-rigidly. Checked at every frame:

- B shows what A showed: the radiance seen from the camera at the point the drag took to B,
  carried to the frame (the same triangle and barycentrics), against the unedited radiance
  at the carried A, both read through a one-pixel camera aimed exactly at the point;
- every pixel against an independent reference: the pixel's surface point located on the
  frame's mesh with libigl, taken to the rest pose by its barycentrics, L evaluated there
  exactly (the product's host evaluator, the definition of an edit), L located on the rest
  mesh with libigl and carried to the frame by its barycentrics, the normal there blended
  from Mitsuba's own vertex normals of the frame, and equation (3) in numpy.
"""

from __future__ import annotations

import json

import meshscene as ms
import mitsuba as mi
import numpy as np
import pytest
import reference as ref

import mi_shadeedit as se
from mi_shadeedit.animation import CameraPath, MeshSequence, Shot
from mi_shadeedit.geometry import SurfacePoints
from mi_shadeedit.geometry.generate import waving_figure, write_sequence
from mi_shadeedit.kernels import KernelLog

LIGHT = (1.0, 1.5, -1.0)
FRAMES = 20
#: B shows A to within this fraction at every frame (the still frame's bound, test_meshes).
B_SHOWS_A = 0.005
#: (max, mean) per-pixel error of an edit at 64 x 64 (the still frame's, test_meshes).
BOUNDS = (0.02, 5e-4)
#: On the arm, in front (object space): the drag takes the arm's highlight at A to B, down
#: and in towards the shoulder (its default radius, 0.53, reaches the body).
A_POINT, B_POINT = (0.50, -0.09, 0.46), (0.36, -0.12, 0.36)


@pytest.fixture(scope="module")
def figure(tmp_path_factory):
    """(scene path, sequence pattern, positions (F, V, 3), faces) of the waving figure."""
    folder = tmp_path_factory.mktemp("figure")
    p, f, _ = waving_figure(FRAMES)
    write_sequence(folder, p, f, pattern="body_{frame:04d}.ply")
    # Framed on the shoulder: the arm, the body beside it, and where the arm waves to.
    scene = ms.write_scene(folder, folder / "body_0000.ply", name="body", size=64,
                           origin=(0.45, -4.5, 0.75), target=(0.45, 0, 0.35), fov=16)
    return scene, str(folder / "body_####.ply"), p, f


def _shot(figure, edited=True, points=(A_POINT, B_POINT), **kwargs):
    scene, pattern, _, _ = figure
    s = se.Session(scene)
    if edited:
        s.drag(*points)
    return s, Shot(s, MeshSequence.from_pattern(pattern), **kwargs)


def _carried(point, rest, pose, faces):
    """A rest-pose surface point carried to a pose: the same triangle and barycentrics."""
    _, tri, bary = ref.closest_on_mesh(np.asarray(point, float)[None], rest, faces)
    return (bary[:, :, None] * pose[faces[tri]]).sum(1)[0]


def _probe(session, target):
    """The radiance seen from the scene's camera at the surface point ``target`` (world)."""
    eye = np.array(session.sensor.world_transform().matrix).reshape(4, 4)[:3, 3]
    sensor = se.load_dict({
        "type": "perspective", "fov": 1e-3,
        "to_world": mi.ScalarTransform4f().look_at(origin=eye.tolist(),
                                                   target=list(map(float, target)),
                                                   up=[0, 0, 1]),
        "film": {"type": "hdrfilm", "width": 1, "height": 1, "rfilter": {"type": "box"}},
        "sampler": {"type": "stratified", "jitter": False, "sample_count": 1},
    })
    return float(session.render(sensor=sensor)[0, 0, 0])


#: Drags on the arm: across it (its highlight down towards the shoulder), and along it into
#: the bend of the skinning (where a lattice made at rest is 0.65% off at the pose with the
#: arm up: the lattices are checked in the shot's poses too).
DRAGS = {"across": (A_POINT, B_POINT), "into the bend": ((0.52, -0.12, 0.40),
                                                          (0.36, -0.12, 0.40))}


@pytest.mark.parametrize("drag", list(DRAGS))
def test_b_shows_what_a_showed_at_every_frame(figure, drag):
    _, _, positions, faces = figure
    edited, shot = _shot(figure, points=DRAGS[drag])
    plain, plain_shot = _shot(figure, edited=False)
    a, b = edited.edits.drags[0].source, edited.edits.drags[0].target
    seen = []
    for k in range(FRAMES):
        shot.show(k)
        plain_shot.show(k)
        a_k = _carried(a, positions[0], positions[k], faces)
        b_k = _carried(b, positions[0], positions[k], faces)
        want, got = _probe(plain, a_k), _probe(edited, b_k)
        unedited_b = _probe(plain, b_k)
        assert want > 0.05, (k, want)
        assert abs(got - want) <= B_SHOWS_A * want, (k, want, got)
        seen.append((want, unedited_b))
    # The test can fail: the edit changes B, and the arm's shading changes as it waves.
    assert max(abs(w - u) / w for w, u in seen) > 0.03
    assert np.ptp([w for w, _ in seen]) > 0.05


def _pose_reference(session, drags, rest, pose, faces, seed=0):
    """Equation (3) per pixel at one pose (see the module notes); (value, usable mask)."""
    from mi_shadeedit.edits.evaluate import lookup

    m = session.editable()
    p_world, n_true, hit = ms.pixel_points(session, seed)
    h, w = hit.shape
    pw, nt = p_world.reshape(-1, 3), n_true.reshape(-1, 3)
    x = np.where(hit.reshape(-1, 1), pw, pose[0])  # to_world is the identity
    _, tri, bary = ref.closest_on_mesh(x, pose, faces)
    x0 = (bary[:, :, None] * rest[faces[tri]]).sum(1)
    looked = lookup(list(drags), SurfacePoints(x0, tri, bary), m.surface, m.edits.mode)
    _, l_tri, l_bary = ref.closest_on_mesh(looked.p, rest, faces)
    looked_k = (l_bary[:, :, None] * pose[faces[l_tri]]).sum(1)
    normals = np.array(mi.traverse(m.shape)["vertex_normals"]).reshape(-1, 3)  # Mitsuba's
    n = ref.mesh_normal(normals.astype(np.float64), faces, l_tri, l_bary)
    eye = np.array(session.sensor.world_transform().matrix).reshape(4, 4)[:3, 3]
    v = eye - looked_k
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v_true = eye - pw
    v_true /= np.linalg.norm(v_true, axis=1, keepdims=True)
    lvec = np.broadcast_to(-np.asarray(LIGHT) / np.linalg.norm(LIGHT), pw.shape)
    value = ref.phong_lambert(n, v, lvec, 0.6, 0.4, 30, n_true=nt, v_true=v_true)
    usable = (hit.ravel() & (np.sum(v_true * nt, -1) > 0.25)
              & (np.abs(np.sum(lvec * nt, -1)) > 0.1) & (np.abs(np.sum(lvec * n, -1)) > 0.05)
              & ms.lit(session, pw, nt, LIGHT))
    usable = ms.erode(usable.reshape(h, w) & ~ms.lookup_jumps(
        n.reshape(h, w, 3), looked_k.reshape(h, w, 3), pw.reshape(h, w, 3)))
    return value.reshape(h, w), usable


def test_every_pixel_of_every_frame_matches_the_reference(figure):
    _, _, positions, faces = figure
    s, shot = _shot(figure)
    for k in range(FRAMES):
        shot.show(k)
        want, ok = _pose_reference(s, s.edits.drags, positions[0], positions[k], faces)
        plain, _ = _pose_reference(s, [], positions[0], positions[k], faces)
        got = ms.render(s)
        assert ok.sum() > 300, k
        err = np.abs(got - want)[ok]
        assert err.max() < BOUNDS[0] and err.mean() < BOUNDS[1], (k, err.max(), err.mean())
        assert (np.abs(want - plain)[ok] > 0.05).sum() > 20, k  # the edit shows, every frame


def test_the_rest_frame_shows_the_still_edit_and_close_goes_back(figure):
    s, shot = _shot(figure)
    still = s.render(spp=1)
    shot.show(0)
    carried = s.render(spp=1)
    # Carried through surface coordinates, with the lattices the poses need: within the
    # still's accuracy (test_meshes).
    diff = np.abs(carried - still)
    assert diff.max() < BOUNDS[0] and diff.mean() < BOUNDS[1], (diff.max(), diff.mean())
    shot.show(5)
    assert np.abs(s.render(spp=1) - still).max() > 0.05  # the arm moved
    shot.close()
    assert np.array_equal(s.render(spp=1), still)  # the rest pose, bit for bit
    s.undo()
    s.drag(A_POINT, B_POINT)  # editing after a shot works as before
    assert np.array_equal(s.render(spp=1), still)


def test_frames_render_without_compiling_kernels(figure):
    s, shot = _shot(figure, camera=CameraPath.turntable(90))
    s.key(0, radius=0.3)
    s.key(19, radius=0.6)
    shot.render(0, spp=2)
    shot.render(1, spp=2)
    with KernelLog() as log:
        for k in range(2, 6):
            shot.render(k, spp=2)
    assert log.launches > 0 and log.compiled == 0, log.entries


def test_a_frame_renders_the_same_whatever_came_before(figure):
    import gc

    gc.collect()  # earlier tests' scenes die now, not between the renders compared
    _, shot = _shot(figure, camera=CameraPath.turntable(90))
    first = shot.render(7, spp=2, seed=3)
    for k in (0, 12, 3):
        shot.render(k, spp=2, seed=3)
    assert np.array_equal(shot.render(7, spp=2, seed=3), first)
    # Another scene alive in the process: Mitsuba compiles its virtual calls (materials,
    # emitters) over every instance alive, so the kernels change, and the last bits may
    # (2e-7 seen). One process per scene, the command's and each worker's, is bit for bit
    # (test_farm).
    _, other = _shot(figure, camera=CameraPath.turntable(90))
    assert np.abs(other.render(7, spp=2, seed=3) - first).max() <= 1e-5


def test_pose_normals_follow_mitsubas_rule_and_are_the_same_every_time(tmp_path):
    # Mitsuba sums a mesh's vertex normals with parallel float atomics: past ~50k faces
    # their last bits change from update to update (seen: 3 of 20 at 81,920 faces), and
    # so would a frame's pixels. The product's are Mitsuba's rule summed in a fixed order.
    from mi_shadeedit.bsdf import NORMAL_ATTRIBUTE
    from mi_shadeedit.editable import vertex_normals
    from mi_shadeedit.geometry.generate import icosphere
    from mi_shadeedit.geometry.meshio import write_ply
    from mi_shadeedit.geometry.topology import angle_weighted_normals

    p, f, _ = icosphere(6)  # 81,920 faces
    p = p * (1 + 0.1 * np.sin(5 * p[:, :1]))
    n = vertex_normals(p, f)
    assert all(np.array_equal(vertex_normals(p, f), n) for _ in range(5))
    assert np.abs(n - angle_weighted_normals(p, f)).max() < 1e-5  # the rule (float32 input)
    mesh = mi.Mesh("m", len(p), len(f), has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(p.astype(np.float32).ravel())
    params["faces"] = mi.UInt32(f.astype(np.uint32).ravel())
    params.update()
    mitsuba = np.array(params["vertex_normals"]).reshape(-1, 3)
    assert np.abs(n - mitsuba).max() < 2e-5  # Mitsuba's own, to its float32 rounding

    poses = np.stack([p * (1 + 0.05 * k, 1, 1) for k in range(3)])
    write_ply(tmp_path / "rest.ply", poses[0], f, None)  # no normals: Mitsuba computes them
    scene = ms.write_scene(tmp_path, tmp_path / "rest.ply", name="ball", size=16)
    s = se.Session(scene)
    a, b = (p[np.argmax(p @ np.array(d))] for d in ((0.3, -0.9, 0.3), (0.4, -0.8, 0.4)))
    s.drag(tuple(a), tuple(b), radius=0.3)
    shot = Shot(s, MeshSequence.from_arrays(poses, f))
    key = f"{s.editable().key_normal[: -len(NORMAL_ATTRIBUTE)]}vertex_normals"
    seen = []
    for frame in (2, 1, 2):
        shot.show(frame)
        seen.append(np.array(s.params[key]).reshape(-1, 3))
    assert np.array_equal(seen[0], seen[2])
    assert np.array_equal(seen[0], vertex_normals(poses[2], f))
    shot.close()


# ------------------------------------------------------------------------ keyframes
def _sphere():
    s = se.Session("sphere", width=48, height=48)
    s.drag((0.0, -0.9, 0.44), (0.2, -0.95, 0.24), radius=0.6)
    return s


def test_at_a_key_the_frame_is_the_still_render_of_that_keys_edit():
    s = _sphere()
    b1 = (0.35, -0.93, 0.1)
    s.key(0, radius=0.6)
    keys = s.key(10, target=b1, radius=0.9)
    target_10 = dict(keys.tracks)["target"][0][1]
    shot = Shot(s, frames=range(0, 21))
    still = se.Session("sphere", width=48, height=48)
    still.edit(se.Drag(s.edits.drags[0].source, target_10, radius=0.9))
    assert np.array_equal(shot.render(10, spp=2), still.render(spp=2, seed=10, passes=True))
    assert not np.array_equal(shot.render(0, spp=2), shot.render(10, spp=2))


def test_between_keys_parameters_interpolate_linearly_and_points_stay_on_the_surface():
    s = _sphere()
    b0 = s.edits.drags[0].target
    b1 = np.array([0.35, -0.93, 0.1]) / np.linalg.norm([0.35, -0.93, 0.1])
    s.key(0, target=b0, radius=0.5)
    s.key(10, target=tuple(b1), radius=0.9)
    s.key(20, radius=0.7)
    for frame in (0, 2.5, 5, 10, 15, 25, -3):
        g = s.edits_at(frame)[0]
        t = min(max(frame / 10, 0), 1)
        mid = (1 - t) * np.asarray(b0) + t * b1
        assert np.allclose(g.target, mid / np.linalg.norm(mid), atol=1e-12), frame
        radius = np.interp(frame, [0, 10, 20], [0.5, 0.9, 0.7])
        assert g.radius == pytest.approx(radius, abs=1e-12), frame
        assert g.source == s.edits.drags[0].source  # not keyed: its own value


def test_operator_parameters_take_keys():
    s = se.Session("sphere", width=32, height=32)
    s.edit({"type": "scale", "center": [0, -1, 0], "factor": 1.5, "radius": 0.8})
    s.edit({"type": "rotate", "center": [0, -1, 0], "angle": 10, "radius": 0.8})
    s.key(0, edit=0, factor=1.5)
    s.key(8, edit=0, factor=2.5)
    s.key(0, angle=10)
    s.key(4, angle=50)
    scale, rotate = s.edits_at(2)
    assert scale.factor == pytest.approx(1.75) and rotate.angle == pytest.approx(30)
    with pytest.raises(se.ShadeEditError, match="factor"):
        s.key(3, edit=0, factor=-1)
    with pytest.raises(se.ShadeEditError, match="has no parameter 'angle'"):
        s.key(3, edit=0, angle=5)


def test_undo_and_redo_take_back_keys_and_edits_in_order():
    s = _sphere()
    first = s.edits.drags[0]
    s.key(0, radius=0.5)
    s.key(10, radius=0.9)
    s.drag((0.0, -0.95, -0.31), (0.1, -0.97, -0.2), radius=0.5)
    s.key(5, radius=0.7)  # on the second edit
    assert set(s.keys()) == {0, 1}
    s.undo()
    assert set(s.keys()) == {0} and len(s.edits) == 2
    s.undo()
    assert len(s.edits) == 1
    s.undo()
    assert dict(s.keys()[0].tracks)["radius"] == ((0, 0.5),)
    s.undo()
    s.undo()
    assert s.keys() == {} and s.edits.drags == []
    for _ in range(5):
        s.redo()
    assert len(s.edits) == 2 and set(s.keys()) == {0, 1}
    assert s.edits.drags[0] == first
    s.undo()  # the second edit's key
    s.undo()  # the second edit
    s.drag((0.0, -0.95, -0.31), (0.1, -0.96, -0.26), radius=0.5)  # a new edit there
    assert set(s.keys()) == {0}  # the undone edit's keys went with it


def test_keys_live_in_the_edit_file_and_older_files_still_load(tmp_path):
    s = _sphere()
    s.save_edits(tmp_path / "still.json")
    assert json.loads((tmp_path / "still.json").read_text())["version"] == 2
    s.key(0, radius=0.5)
    s.key(10, target=(0.35, -0.93, 0.1), radius=0.9)
    s.save_edits(tmp_path / "keyed.json")
    data = json.loads((tmp_path / "keyed.json").read_text())
    assert data["version"] == 3 and set(data["edits"][0]["keys"]) == {"radius", "target"}
    again = se.Session("sphere", width=48, height=48)
    again.load_edits(tmp_path / "keyed.json")
    assert again.keys() == s.keys()
    assert again.edits_at(4) == s.edits_at(4)
    older = se.Session("sphere", width=48, height=48)
    older.load_edits(tmp_path / "still.json")
    assert older.keys() == {} and older.edits.drags == s.edits.drags


@pytest.mark.parametrize("keys, message", [
    ({"radius": [[5, 0.5], [2, 0.6]]}, "before frame 5"),
    ({"radius": [[5, 0.5], [5, 0.6]]}, "repeats frame 5"),
    ({"radius": [[1.5, 0.5]]}, "whole frame number"),
    ({"radius": [[1, -0.5]]}, "radius"),
    ({"radius": [[1, "big"]]}, "must be a number"),
    ({"target": [[1, [0, 1]]]}, "three"),
    ({"kernel": [[1, 0.5]]}, "no parameter 'kernel'"),
    ({"radius": []}, "non-empty"),
    ([1, 2], "must be an object"),
])
def test_bad_keys_in_an_edit_file_are_one_line(tmp_path, keys, message):
    s = _sphere()
    s.save_edits(tmp_path / "e.json")
    data = json.loads((tmp_path / "e.json").read_text())
    data["version"] = 3
    data["edits"][0]["keys"] = keys
    (tmp_path / "e.json").write_text(json.dumps(data))
    with pytest.raises(se.ShadeEditError, match=message) as e:
        se.Session("sphere", width=16, height=16).load_edits(tmp_path / "e.json")
    assert "\n" not in str(e.value) and "edit 1" in str(e.value)
    data["version"] = 2
    (tmp_path / "e.json").write_text(json.dumps(data))
    with pytest.raises(se.ShadeEditError, match="keyframes need version 3"):
        se.Session("sphere", width=16, height=16).load_edits(tmp_path / "e.json")


# ------------------------------------------------------------------------ camera paths
def test_camera_paths(tmp_path):
    s = _sphere()
    base = np.array(s.sensor.world_transform().matrix).reshape(4, 4)
    turn = CameraPath.turntable(90)
    assert np.allclose(turn.to_world(0, range(10), base, (0, 0, 0)), base)
    quarter = turn.to_world(10, range(0, 40), base, (0, 0, 0))  # 90 * 10/40 degrees
    assert np.degrees(np.arccos(np.dot(quarter[:3, 3], base[:3, 3])
                                / np.linalg.norm(base[:3, 3]) ** 2)) == pytest.approx(22.5)
    path = tmp_path / "camera.json"
    path.write_text(json.dumps({"keys": [
        {"frame": 0, "origin": [0, -4, 0], "target": [0, 0, 0]},
        {"frame": 10, "origin": [4, 0, 0], "target": [0, 0, 1], "up": [0, 0, 1]}]}))
    keyed = CameraPath.load(path)
    m = keyed.to_world(5, range(11), base, None)
    assert np.allclose(m[:3, 3], [2, -2, 0])
    assert np.allclose(m[:3, 2], np.array([-2, 2, 0.5]) / np.linalg.norm([-2, 2, 0.5]))
    shot = Shot(s, frames=range(11), camera=keyed)
    near = shot.render(0, spp=1)
    assert near[..., 0].max() > 0.1
    shot.close()
    assert np.allclose(np.array(s.sensor.world_transform().matrix).reshape(4, 4), base)


@pytest.mark.parametrize("data, message", [
    ({"keys": []}, "empty"),
    ({"keys": [{"frame": 0, "origin": [0, 0, 1]}]}, "no \"target\""),
    ({"keys": [{"frame": 0, "origin": [0, 0, 1], "target": [0, 0, 1]}]}, "same point"),
    ({"keys": [{"frame": 0, "origin": [0, 0, 1], "target": [0, 0, 0]}]}, "along the view"),
    ({"keys": [{"frame": 3, "origin": [0, -1, 0], "target": [0, 0, 0]},
               {"frame": 3, "origin": [0, -2, 0], "target": [0, 0, 0]}]}, "repeats"),
    ({"keys": [{"frame": 0.5, "origin": [0, -1, 0], "target": [0, 0, 0]}]}, "whole number"),
    ({"cams": []}, "must be an object"),
])
def test_bad_camera_paths_are_one_line(data, message):
    with pytest.raises(se.ShadeEditError, match=message) as e:
        CameraPath.keyed(data)
    assert "\n" not in str(e.value)


# ------------------------------------------------------------------------ sequences
def test_mesh_sequence_patterns_and_errors(figure, tmp_path):
    _, pattern, positions, faces = figure
    seq = MeshSequence.from_pattern(pattern)
    assert seq.frames == list(range(FRAMES)) and seq.vertex_count == positions.shape[1]
    assert np.allclose(seq.positions(7), positions[7], atol=1e-6)
    braces = MeshSequence.from_pattern(pattern.replace("####", "{frame:04d}"), frames=[2, 3])
    assert braces.frames == [2, 3]
    printf = MeshSequence.from_pattern(pattern.replace("####", "%04d"))
    assert len(printf) == FRAMES
    cases = [
        (lambda: MeshSequence.from_pattern(str(tmp_path / "x.ply")), "no frame number"),
        (lambda: MeshSequence.from_pattern(str(tmp_path / "x_####.ply")), "no mesh file"),
        (lambda: MeshSequence.from_pattern(pattern, frames=[0, 40]), "frame 40: mesh file"),
        (lambda: MeshSequence.from_pattern(pattern, frames=[]), "no frames"),
        (lambda: MeshSequence.from_pattern(pattern.replace("####", "###")),
         "numbered with 4 digits .*: write the frame number as ####"),
        (lambda: seq.pose(99), "not in the mesh sequence"),
        (lambda: MeshSequence.from_arrays(positions[0], faces), "(F, V, 3)"),
        (lambda: MeshSequence.from_arrays(positions, faces + 10_000), "index vertices"),
        (lambda: MeshSequence.from_arrays(positions * np.nan, faces), "NaN"),
    ]
    for make, message in cases:
        with pytest.raises(se.ShadeEditError, match=message) as e:
            make()
        assert "\n" not in str(e.value)


def test_topology_that_changes_is_one_line(figure, tmp_path):
    scene, pattern, positions, faces = figure
    write_sequence(tmp_path, positions[:3], faces, pattern="b_{frame:04d}.ply")
    other, f2, _ = waving_figure(2, subdivisions=2)
    write_sequence(tmp_path, other[1:], f2, pattern="b_{frame:04d}.ply")  # frame 0 replaced
    with pytest.raises(se.ShadeEditError, match="same topology") as e:
        MeshSequence.from_pattern(str(tmp_path / "b_####.ply"))
    assert "b_0001.ply" in str(e.value) or "b_0000.ply" in str(e.value)
    s = se.Session(scene)
    small = MeshSequence.from_arrays(other, f2)
    with pytest.raises(se.ShadeEditError, match="is not the scene's mesh"):
        Shot(s, small)
    moved = MeshSequence.from_arrays(positions + 0.1, faces)
    with pytest.raises(se.ShadeEditError, match="rest pose"):
        Shot(s, moved)
    with pytest.raises(se.ShadeEditError, match="outside the mesh sequence"):
        Shot(s, MeshSequence.from_arrays(positions, faces), frames=range(15, 25))


def test_a_sequence_made_in_python(figure):
    scene, _, positions, faces = figure
    s = se.Session(scene)
    s.drag(A_POINT, B_POINT)
    from_files = Shot(s, MeshSequence.from_pattern(figure[1])).render(6, spp=1)
    s2 = se.Session(scene)
    s2.drag(A_POINT, B_POINT)
    # The files hold float32 positions: the same poses as arrays render the same.
    arrays = MeshSequence.from_arrays(positions.astype(np.float32), faces)
    assert np.abs(Shot(s2, arrays).render(6, spp=1) - from_files).max() < 1e-5
