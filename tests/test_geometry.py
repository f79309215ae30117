"""The sphere surface, the vertex map and the generated UV-sphere mesh."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from conftest import ROOT

import mi_shadeedit as se
from mi_shadeedit.geometry.uvsphere import uv_sphere, write_uv_sphere

RNG = np.random.default_rng(1)


def _points(n=2000):
    p = RNG.normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def test_uv_round_trip_and_conventions():
    s = se.Sphere((1, -2, 0.5), 2.0)
    p = s.center + 2.0 * _points()
    uv = s.to_uv(mi.Point3f(*p.T.astype(np.float32)))
    u, v = np.array(uv)
    assert (u >= 0).all() and (u < 1).all() and (v >= 0).all() and (v <= 1).all()
    d = (p - s.center) / 2.0
    np.testing.assert_allclose(v, np.arccos(d[:, 2]) / np.pi, atol=2e-6)
    np.testing.assert_allclose(u, np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi) / (2 * np.pi),
                               atol=2e-6)
    back = np.array(s.from_uv(uv)).T
    np.testing.assert_allclose(back, p, atol=2e-5)


def test_projection():
    s = se.Sphere((0, 0, 1), 0.5)
    y = RNG.normal(size=(100, 3))
    got = s.project_np(y)
    want = np.array([0, 0, 1]) + 0.5 * (y - [0, 0, 1]) / np.linalg.norm(y - [0, 0, 1], axis=1,
                                                                         keepdims=True)
    np.testing.assert_allclose(got, want, atol=1e-6)
    np.testing.assert_allclose(s.project_np(np.array([[0, 0, 1.0]])), [[0, 0, 1.0]])  # centre
    assert np.isinf(s.distance(np.array([[0, 0, 1.0]])))[0]
    np.testing.assert_allclose(s.distance(np.array([[0, 0, 2.0]])), [0.5], atol=1e-6)


@pytest.mark.parametrize("bad", [dict(radius=0), dict(radius=float("nan")),
                                 dict(center=(0, float("inf"), 0))])
def test_bad_spheres(bad):
    with pytest.raises(se.ShadeEditError):
        se.Sphere(**bad)


def test_vertex_map_normals_and_positions_across_seam_and_poles():
    vm = se.VertexMap(se.Sphere(), (64, 32))
    assert vm.normals.shape == (33, 65, 3) and vm.positions.shape == (33, 65, 3)
    # Samples right at the seam, at the poles and everywhere else: bilinear interpolation of
    # unit normals on a 64 x 32 grid stays within 1.5e-3 rad of the true normal.
    u = np.concatenate([RNG.random(500), [0, 1e-7, 1 - 1e-7, 1.0] * 5])
    v = np.concatenate([RNG.random(500), [0, 0.5, 1.0, 1e-6, 0.3] * 4])
    uv = mi.Point2f(u.astype(np.float32), v.astype(np.float32))
    n = np.array(vm.normal(uv)).T
    true = np.array(se.Sphere().normal_from_uv(uv)).T
    angle = np.arccos(np.clip(np.sum(n * true, 1), -1, 1))
    assert angle.max() < 1.5e-3
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-6)
    # Positions are not renormalised: bilinear interpolation sags inside the sphere by at most
    # (du^2 + dv^2) / 8 for cells of du = 2 pi / 64, dv = pi / 32 rad.
    pos = np.array(vm.position(uv)).T
    sag = ((2 * np.pi / 64) ** 2 + (np.pi / 32) ** 2) / 8
    assert np.abs(np.linalg.norm(pos, axis=1) - 1).max() <= sag


def test_committed_mesh_is_the_generator_output(tmp_path):
    write_uv_sphere(tmp_path / "s.ply")
    assert (tmp_path / "s.ply").read_bytes() == (
        ROOT / "scenes" / "meshes" / "uvsphere.ply").read_bytes()


def test_mesh_is_outward_and_has_the_lookup_attribute(tmp_path):
    pos, nrm, uvs, faces = uv_sphere((16, 8))
    path = tmp_path / "s.ply"
    write_uv_sphere(path, (16, 8))
    mesh = mi.load_dict({"type": "ply", "filename": str(path)})
    assert mesh.has_attribute("vertex_lookup")
    assert mesh.face_count() == len(faces) == 2 * 16 * 8 - 2 * 16
    fn = np.array([np.array(mesh.face_normal(i)).ravel() for i in range(mesh.face_count())])
    centroid = pos[faces].mean(1)
    assert (np.sum(fn * centroid, 1) > 0).all()  # every face faces away from the centre
    params = mi.traverse(mesh)
    np.testing.assert_array_equal(np.array(params["vertex_lookup"]).reshape(-1, 3),
                                  pos.astype(np.float32))
    assert dr.width(params["vertex_texcoords"]) == 2 * len(uvs)


def test_the_mesh_generator_command_refuses_what_it_cannot_do(tmp_path, capsys):
    from mi_shadeedit.geometry.generate import main

    (tmp_path / "folder.ply").mkdir()  # a folder where the file would go
    out = tmp_path / "lumpy.ply"
    assert main(["lumpy_sphere", str(out), "subdivisions=1"]) == 0 and out.stat().st_size
    for argv, said in (
        (["lumpy_sphere", str(tmp_path / "x.stl")], "must be a .ply or .obj file"),
        (["lumpy_sphere", str(out), "subdivision=2"],
         "no option subdivision (its options: subdivisions, amplitude, seed)"),
        (["lumpy_sphere", str(out), "subdivisions=two"], "not a Python literal"),
        # The option as the user gave it, not the icosphere inside (it used to say
        # "icosphere needs subdivisions >= 0"; 1.5 was cut to 1).
        (["lumpy_sphere", str(out), "subdivisions=-1"],
         "subdivisions must be an integer from 0 to 10, got -1"),
        (["two_parts", str(out), "subdivisions=1.5"], "got 1.5"),
        # It used to say only "'int' object is not iterable"; a missing folder, a traceback.
        (["torus", str(out), "segments=2"],
         "torus needs segments as two whole numbers, e.g. segments=(96,48), got 2"),
        (["knot", str(out), "segments=(64,4.5)"], "knot needs segments as two whole numbers"),
        # No cap once took the process to 24 GB (killed, no message).
        (["torus", str(out), "segments=(1e9,3)"],
         "torus segments=1000000000,3 make 3,000,000,000 vertices; at most 10,485,762"),
        (["knot", str(out), "segments=(1e400,3)"], "knot needs segments as two whole numbers"),
        # A traceback, numpy's words, and files of invalid positions, before.
        (["lumpy_sphere", str(out), "seed=-1"], "seed must be a whole number >= 0, got -1"),
        (["lumpy_sphere", str(out), "seed=1.5"], "seed must be a whole number >= 0, got 1.5"),
        (["torus", str(out), "major=1e300", "minor=1"], "beyond what a mesh file holds"),
        (["lumpy_sphere", str(out), "amplitude=1e300"], "beyond what a mesh file holds"),
        (["torus", str(out), "major=inf"], "major must be a finite number, got inf"),
        (["knot", str(out), "tube='thick'"], "tube must be a finite number, got 'thick'"),
        (["torus", str(tmp_path / "missing" / "t.ply")], "the output's folder does not exist"),
        (["torus", str(tmp_path / "folder.ply")], "cannot write"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert said in err and "\n" not in err.strip(), err
    assert not (tmp_path / "x.stl").exists()
    assert main(["lumpy", str(out)]) == 2
    assert "no shape 'lumpy' (shapes: torus, knot" in capsys.readouterr().err
    assert main(["--help"]) == 0  # each shape with its options, which only a typo showed
    assert "lumpy_sphere    subdivisions=4, amplitude=0.15, seed=0" in capsys.readouterr().out
