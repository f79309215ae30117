"""One drag A -> B: B shows what A showed; outside the kernel nothing changes; Fig. 1."""

import mitsuba as mi
import numpy as np
from conftest import SPHERE_XML, positions

import mi_shadeedit as se

# A far camera with a narrow field of view: nearly orthographic, so the view direction at A
# and at B is the same and "B shows what A showed" holds for the highlight too.
ORTHO = {"distance": 60, "fov": 2.2, "width": 128, "height": 128}


def _max_edge(session):
    faces, p = session.editable().faces, session.editable().rest
    return max(np.linalg.norm(p[faces[:, i]] - p[faces[:, (i + 1) % 3]], axis=1).max()
               for i in range(3))


def test_target_shows_what_source_showed():
    s = se.Session(SPHERE_XML, **ORTHO)
    before = s.render(spp=64, seed=1)
    # A diffuse-only pixel, and one on the flank of the highlight.
    for (ax, ay), (bx, by) in [((40, 85), (75, 95)), ((47, 45), (70, 60))]:
        s.drag_pixels((ax, ay), (bx, by))  # default radius: 3 |A - B|
        after = s.render(spp=64, seed=2)
        want, got = before[ay, ax, 0], after[by, bx, 0]
        assert abs(got - want) <= 0.02 * want, (want, got)
        # ... and it really changed there.
        assert abs(before[by, bx, 0] - want) > 0.05 * want
        s.undo()


def test_wendland_leaves_everything_beyond_the_radius_bit_for_bit():
    s = se.Session(SPHERE_XML, width=96, height=96)
    before = s.render(spp=1, seed=3)
    radius = 0.5
    drag = s.drag((-0.2, -0.95, 0.2), (0.1, -0.97, 0.0), radius=radius)
    after = s.render(spp=1, seed=3)
    b = np.array(drag.target)
    # Vertices: exactly the rest position beyond the radius.
    # (the sphere's object space is its world space: the scene has no to_world)
    mesh = s.editable()
    own = mi.traverse(mesh.shape)
    for key, rest in (("position", "vertex_positions"), ("normal", "vertex_normals")):
        looked = np.array(s.params[getattr(mesh, f"key_{key}")]).reshape(-1, 3)
        rest = np.array(own[rest]).reshape(-1, 3)
        far_v = np.linalg.norm(mesh.rest - b, axis=1) > radius
        assert np.array_equal(looked[far_v], rest[far_v])
        assert not np.array_equal(looked[~far_v], rest[~far_v])
    # Pixels: a pixel is interpolated from its triangle's vertices, so every pixel farther
    # than radius + one edge from B has all its vertices outside, and is unchanged bit for bit.
    p, hit = positions(s, seed=3)
    far = np.linalg.norm(p - b, axis=-1) > radius + _max_edge(s)
    assert far[hit].sum() > 1000
    assert np.array_equal(after[far], before[far])
    near = hit & (np.linalg.norm(p - b, axis=-1) < radius * 0.5)
    assert np.abs(after[near] - before[near]).max() > 0.05


def _highlight(image, threshold=0.5):
    ys, xs = np.nonzero(image[..., 0] > threshold)
    pts = np.stack([xs, ys], 1).astype(float)
    centroid = pts.mean(0)
    evals, evecs = np.linalg.eigh(np.cov((pts - centroid).T))
    return centroid, np.sqrt(evals[1] / evals[0]), evecs[:, 1], len(pts)


def test_fig1_dragging_the_highlight_edge_outward_makes_an_ellipse():
    # kd = 0 isolates the highlight, as in the paper's Fig. 1.
    s = se.Session(SPHERE_XML, width=128, height=128, kd=0.0, ks=1.0)
    before = s.render(spp=16, seed=0)
    c0, aspect0, _, area0 = _highlight(before)
    assert aspect0 < 1.2  # round to begin with
    r_px = np.sqrt(area0 / np.pi)
    direction = np.array([1.0, 1.0]) / np.sqrt(2)  # towards the lower right
    a_px = c0 + r_px * direction
    b_px = c0 + 3 * r_px * direction
    drag = s.drag_pixels(tuple(a_px), tuple(b_px))  # default kernel: wendland, r = 3 |A - B|
    after = s.render(spp=16, seed=0)
    c1, aspect1, axis1, _ = _highlight(after)
    assert aspect1 > 1.5
    assert abs(axis1 @ direction) > 0.8  # elongated along the drag
    assert (c1 - c0) @ direction > 0.25 * r_px  # centroid moved towards B
    assert drag.kernel == "wendland"



def test_the_freed_heap_is_handed_back_when_an_edit_rests_never_while_it_moves(monkeypatch):
    import mi_shadeedit.session as session_module

    calls = []
    monkeypatch.setattr(session_module, "release_free_memory", lambda: calls.append(1))
    s = se.Session(SPHERE_XML, width=32, height=32)
    calls.clear()
    drag = s.begin_drag((-0.18, -0.967, 0.18))
    for t in ((0.0, -0.99, 0.1), (0.05, -0.997, -0.05)):
        drag.preview(t)
    assert calls == []  # every move of the drag: not one
    drag.commit()
    assert calls == [1]  # at rest: once


def test_release_free_memory_lowers_the_resident_size():
    import sys

    from mi_shadeedit.heap import release_free_memory

    if not sys.platform.startswith("linux"):
        assert release_free_memory() is False
        return

    def rss():
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))

    # Blocks below glibc's mmap threshold, written, then three in four freed: the heap keeps
    # those pages (the kept ones pin it) until trimmed.
    blocks = [bytearray(b"x" * 60_000) for _ in range(4000)]  # 240 MB
    kept = blocks[::4]  # noqa: F841
    del blocks
    before = rss()
    assert release_free_memory() is True
    assert rss() < before - 100_000  # KiB: most of the 180 MB freed is back
