"""Unedited, `paper` normalisation: the render equals equation (3) evaluated in numpy."""

import numpy as np
from conftest import SPHERE_XML, reference_render

import mi_shadeedit as se

# Silhouettes of the tessellated sphere, seen from the camera or from the light (where the
# faceted mesh shadows itself), are excluded: there the mesh and the analytic sphere differ.
MIN_COS = 0.2


def test_unedited_render_matches_equation_3():
    s = se.Session(SPHERE_XML, width=96, height=96)
    image = s.render(spp=1, seed=7)
    ref, hit, cos_view, cos_light, _ = reference_render(s, seed=7)
    inner = hit & (cos_view > MIN_COS) & (np.abs(cos_light) > 0.05)
    assert inner.sum() > 3000
    assert np.abs(image[..., 0] - ref)[inner].max() < 1e-3
    # Grey material: all channels equal; background black.
    assert np.array_equal(image[..., 0], image[..., 2])
    assert np.all(image[~hit] == 0)


def test_parameters_from_the_command_line_defaults():
    # ks, kd, n and the light direction are scene parameters: -D key=value.
    light = (-1.0, 1.0, -0.5)
    s = se.Session(SPHERE_XML, width=64, height=64, kd=0.3, ks=0.7, n=12,
                   light="-1, 1, -0.5")
    image = s.render(spp=1, seed=1)
    ref, hit, cos_view, cos_light, _ = reference_render(
        s, seed=1, kd=0.3, ks=0.7, exponent=12, light=light)
    inner = hit & (cos_view > MIN_COS) & (np.abs(cos_light) > 0.05)
    assert np.abs(image[..., 0] - ref)[inner].max() < 1e-3


def test_parameters_change_without_recompiling_and_match():
    s = se.Session(SPHERE_XML, width=64, height=64)
    key = next(k for k in s.params.keys() if k.endswith("bsdf.ks"))
    s.params[key] = 0.0
    s.params.update()
    image = s.render(spp=1, seed=2)
    ref, hit, cos_view, cos_light, _ = reference_render(s, seed=2, ks=0.0)
    inner = hit & (cos_view > MIN_COS) & (np.abs(cos_light) > 0.05)
    assert np.abs(image[..., 0] - ref)[inner].max() < 1e-3
