"""The shipped scenes load, render finite images, and take the shipped edit file."""

import numpy as np
import pytest
from conftest import ROOT, positions

import mi_shadeedit as se

SCENES = sorted((ROOT / "scenes").glob("*.xml"))
#: The edit file each shipped scene is shown with.
EDITS = {"sphere.xml": "fig1_edits.json", "sphere_area.xml": "fig1_edits.json",
         "spot.xml": "spot_edits.json", "knot_torus.xml": "knot_torus_edits.json",
         "figure.xml": "figure_edits.json"}


def test_every_scene_is_tested():
    assert {p.name for p in SCENES} == set(EDITS)


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_scene_renders_and_takes_the_edit(path):
    s = se.Session(path, width=48, height=48)
    before = s.render(spp=4, seed=1)
    s.load_edits(ROOT / "scenes" / EDITS[path.name])
    after = s.render(spp=4, seed=1)
    assert np.isfinite(after).all() and after.max() > 0.2
    assert np.abs(after - before).max() > 0.05


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_shipped_edits_are_sound(path):
    """The examples a newcomer sees first fold nowhere (each drag within its fold bound)."""
    from mi_shadeedit import soundness

    s = se.Session(path, width=32, height=32)
    s.load_edits(ROOT / "scenes" / EDITS[path.name])
    for shape in s.shapes:
        report = soundness.report(s, shape=shape)
        assert report.folded_triangles == 0, report.summary()


def test_area_scene_casts_a_shadow_on_the_floor():
    s = se.Session(ROOT / "scenes" / "sphere_area.xml", width=96, height=96, elevation=35)
    image = s.render(spp=64, seed=0)[..., 0]
    p, hit = positions(s)
    floor = hit & (np.abs(p[..., 2] + 1) < 1e-3)
    # Independent occlusion test: does the unit sphere block the segment from the floor point
    # to the light's centre (-2, -2.5, 2.5)?
    light = np.array([-2.0, -2.5, 2.5])
    d = light - p
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    b = np.sum(p * d, -1)
    blocked = (b * b - (np.sum(p * p, -1) - 1) > 0) & (b < 0)
    shadow, lit = floor & blocked, floor & ~blocked
    assert shadow.sum() > 30 and lit.sum() > 300
    assert image[shadow].mean() < 0.5 * image[lit].mean()


def test_plugin_is_constructed_on_the_loading_thread():
    # Mitsuba's parallel loader would run the Python constructor on a worker thread, which
    # crashed the interpreter in CI; Session loads serially.
    import threading

    import mitsuba as mi

    from mi_shadeedit.bsdf import bsdf_class

    threads = []
    cls = bsdf_class()

    def spy(props):
        threads.append(threading.get_ident())
        return cls(props)

    mi.register_bsdf("shadeedit", spy)
    try:
        for _ in range(4):  # the pool takes the constructor about every other load
            se.Session(ROOT / "scenes" / "sphere.xml", width=16, height=16)
    finally:
        mi.register_bsdf("shadeedit", lambda props: cls(props))
    assert threads == [threading.get_ident()] * 4


def test_background_fills_only_what_no_ray_hits():
    s = se.Session(ROOT / "scenes" / "sphere.xml", width=48, height=48)
    plain = s.render(spp=4, seed=3)
    grey = s.render(spp=4, seed=3, background=(0.2, 0.3, 0.4))
    _, hit = positions(s)  # pixel-centre hits, from an independent integrator
    shifted = [np.roll(hit, d, axis) for d in (1, -1) for axis in (0, 1)]
    inner = np.logical_and.reduce([hit, *shifted])  # hit pixels whose neighbours are hit too
    outer = ~np.logical_or.reduce([hit, *shifted])
    assert inner.sum() > 300 and outer.sum() > 300
    # Shading untouched (the RGBA film's own develop kernel rounds differently: 1 ulp).
    np.testing.assert_allclose(grey[inner], plain[inner], rtol=1e-6, atol=0)
    np.testing.assert_allclose(grey[outer], np.broadcast_to([0.2, 0.3, 0.4], grey[outer].shape),
                               atol=1e-7)
    assert (plain[outer] == 0).all()
    edge = hit ^ inner
    assert (grey[edge] >= plain[edge] - 1e-7).all()  # blended by coverage, never darker


def test_background_needs_an_rgba_sensor_and_rgba_sensors_still_give_rgb():
    s = se.Session(ROOT / "scenes" / "sphere.xml", width=16, height=16)
    with pytest.raises(se.ShadeEditError, match="RGBA"):
        s.render(spp=1, sensor=s.camera(azimuth=10), background=0.5)
    rgba = s.camera(azimuth=10, alpha=True)
    np.testing.assert_allclose(s.render(spp=1, sensor=rgba), s.render(spp=1, sensor=s.camera(
        azimuth=10)), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), "grey", (1, 2)])
def test_background_must_be_a_colour(bad):
    s = se.Session(ROOT / "scenes" / "sphere.xml", width=8, height=8)
    with pytest.raises(se.ShadeEditError, match="background"):
        s.render(spp=1, background=bad)


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_scene_takes_a_colour_for_its_highlight(path):
    # ks is an <rgb>: a grey (the default) or a colour, as `shadeedit new` scenes take it.
    def render(ks):
        return se.Session(path, width=32, height=32, ks=ks).render(spp=4, seed=1)
    green = render("0, 0.9, 0") - render(0)
    # (Where a path tracer's sampling follows ks, red and blue change by noise, which sums
    # to about nothing; the green highlight does not.)
    gain, others = green.sum(axis=(0, 1)), np.abs(green.sum(axis=(0, 1)))[[0, 2]]
    assert green[..., 1].max() > 0.1 and gain[1] > 10 * others.max(), gain


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_a_bundled_scene_takes_a_colour_from_the_command_line(path, tmp_path):
    # (The figure's kd was "$kd, $kd, 0.8": a colour given made seven numbers.)
    import mitsuba as mi

    from mi_shadeedit.cli import main

    def render(kd):
        out = tmp_path / f"{kd}.exr"
        assert main(["render", path.stem, "-D", f"kd={kd}", "-D", "ks=0", "--spp", "2",
                     "--resolution", "32x32", "-o", str(out)]) == 0
        return np.array(mi.Bitmap(str(out)))[..., :3]

    red = (render("0.8,0.1,0.1") - render("0.1,0.1,0.1")).sum(axis=(0, 1))
    assert red[0] > 1 and red[0] > 10 * np.abs(red[1:]).max(), red
