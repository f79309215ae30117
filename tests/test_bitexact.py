"""What an edit does not reach is unchanged bit for bit, in the rendered image too.

A wendland kernel is exactly zero beyond its radius, the lookup of an unreached vertex is the
vertex itself and its normal the shape's own: so the pixels of a part of a mesh the edit
cannot reach, and every pixel after an undo, equal the unedited render exactly (same seed).
"""

from __future__ import annotations

import meshscene as ms
import numpy as np
import pytest
from conftest import ROOT

import mi_shadeedit as se
from mi_shadeedit.geometry.generate import two_parts
from mi_shadeedit.geometry.meshio import write_ply

ANALYTIC_XML = ROOT / "tests" / "data" / "analytic_sphere.xml"


@pytest.fixture(scope="module")
def two_part_scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("two")
    p, f, n = two_parts(gap=0.05)
    write_ply(folder / "two.ply", p, f, normals=n)
    return ms.write_scene(folder, folder / "two.ply", name="two", size=96,
                          origin=(0, -5, 0.5), light=(0.3, 1.0, -0.4))


@pytest.mark.parametrize("distance", ["surface", "euclidean", "geodesic"])
def test_pixels_of_a_part_a_drag_cannot_reach_are_unchanged_bit_for_bit(two_part_scene,
                                                                        distance):
    s = se.Session(two_part_scene)
    before = s.render(spp=2, seed=3)
    p_world, _, hit = ms.pixel_points(s)
    rest = s.editable().rest
    left = rest[:, 0] < 0
    b = rest[np.argmax(np.where(left, rest[:, 0], -np.inf))]  # the left part, at the gap
    a = s.editable().surface.project_np([b + (0, -0.05, 0.12)])[0]
    # Euclidean: a radius that reaches across the gap in space is refused there by the chart:
    # the right part is another part of the surface.
    s.drag(a, b, radius=0.3, distance=distance)
    after = s.render(spp=2, seed=3)
    changed = np.any(after != before, axis=2)
    assert changed[hit & (p_world[..., 0] < 0)].any()  # the edit shows on its own part
    # Pixels wholly on the other part (away from the gap's silhouette, where a pixel may see
    # both parts or the left one's shadow): bit for bit.
    right = hit & (p_world[..., 0] > 0.15)
    assert right.sum() > 200
    assert not changed[right].any(), np.abs(after - before)[right].max()


def test_undo_on_the_analytic_sphere_restores_every_pixel_bit_for_bit():
    s = se.Session(ANALYTIC_XML, width=64, height=64)
    unedited = s.render(spp=2, seed=4)
    s.drag((-0.2, -0.95, 0.2), (0.1, -0.97, 0.0), radius=0.6)
    one = s.render(spp=2, seed=4)
    s.drag((0.5, -0.8, -0.3), (0.3, -0.9, -0.3))
    two = s.render(spp=2, seed=4)
    assert not np.array_equal(one, two) and not np.array_equal(unedited, one)
    s.undo()
    assert np.array_equal(s.render(spp=2, seed=4), one)
    s.undo()
    assert np.array_equal(s.render(spp=2, seed=4), unedited)
    s.redo()
    s.redo()
    assert np.array_equal(s.render(spp=2, seed=4), two)
