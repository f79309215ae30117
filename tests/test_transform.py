"""Edits live in object space: they follow the object when the scene moves it."""

import numpy as np
from conftest import ROOT, SPHERE_XML

import mi_shadeedit as se

MOVED = ROOT / "tests" / "data" / "moved_sphere.xml"
DRAG = ((-0.18, -0.967, 0.18), (0.051, -0.997, -0.051))


def test_moved_scene_renders_the_same_edit():
    here = se.Session(SPHERE_XML, width=96, height=96)
    moved = se.Session(MOVED)
    expected = np.eye(4)
    expected[:3, :3] = 1.5 * np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    expected[:3, 3] = [1, 2, 0.5]
    np.testing.assert_allclose(moved.editable().to_world, expected, atol=1e-5)
    for s in (here, moved):
        s.drag(*DRAG, radius=0.8)
    a, b = here.render(spp=4, seed=1), moved.render(spp=4, seed=1)
    assert np.abs(a - b).max() < 2e-3
    assert np.abs(a - se.Session(SPHERE_XML, width=96, height=96).render(spp=4, seed=1)).max() > 0.1


def test_picking_returns_object_space_points():
    here = se.Session(SPHERE_XML, width=96, height=96)
    moved = se.Session(MOVED)
    for px in [(30, 40), (50, 50), (70, 20)]:
        np.testing.assert_allclose(here.pick(*px).point, moved.pick(*px).point, atol=2e-4)
        assert abs(np.linalg.norm(moved.pick(*px).point) - 1) < 1e-5


def test_orbit_cameras_look_at_the_object_and_are_bounded():
    s = se.Session(SPHERE_XML, width=32, height=32)
    for az in range(0, 360, 15):
        cam = s.camera(azimuth=az, elevation=10)
        m = np.array(cam.world_transform().matrix).reshape(4, 4)
        origin, forward = m[:3, 3], m[:3, 2]
        np.testing.assert_allclose(np.linalg.norm(origin), 4.5, rtol=1e-5)  # same distance
        np.testing.assert_allclose(forward, -origin / np.linalg.norm(origin), atol=1e-5)
    assert len(s.cameras._cache) <= 16
    assert s.camera() is s.sensor


def test_the_load_time_transforms_give_the_values_of_one_whole_pass():
    # At load the identity is applied in place and normals are normalised a block of rows
    # at a time (bounded temporaries); the values must be those of the whole product.
    from mi_shadeedit import editable as ed

    rng = np.random.default_rng(4)
    p = rng.normal(size=(ed.ROWS + 77, 3)) * 10.0 ** rng.integers(-30, 30, size=(1, 3))
    p[:5] = [[0.0, -0.0, 1.0], [-0.0, -0.0, -0.0], [5e-324, -5e-324, 1e150],
             [-1e-310, 3.0, -0.0], [1.0, 0.0, 0.0]]
    eye = np.eye(4)
    want = ed._transform(eye, p)
    got = ed._transform_own(eye, p.copy())
    assert got.tobytes() == want.tobytes()
    moved = np.array([[0, -1, 0, 2], [1, 0, 0, 0], [0, 0, 3, 1], [0, 0, 0, 1]], float)
    assert ed._transform_own(moved, p.copy()).tobytes() == ed._transform(moved, p).tobytes()
    n = p.copy()
    n[7] = 0.0  # a zero normal stays zero
    length = np.linalg.norm(n, axis=1, keepdims=True)
    one_pass = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    assert ed._normalize(n).tobytes() == one_pass.tobytes()
