"""Drag frames re-shaded from a view's cached hits and light samples (mi_shadeedit.reshade).

The reference is Mitsuba's own ``direct`` integrator through ``mi.render``: bit for bit where it
samples as the re-shading does (emitter samples only, scenes/sphere.xml), and in expectation
where it also samples the BSDF (an area light, MIS). Scenes are built here from the
repository's own files.
"""

import mitsuba as mi
import numpy as np
import pytest
from conftest import ROOT, SPHERE_XML

import mi_shadeedit as se
from mi_shadeedit.errors import ShadeEditError
from mi_shadeedit.frames import srgb_frame
from mi_shadeedit.reshade import Reshade, direct_settings, supports

SIZE = (64, 48)


def _session(path=SPHERE_XML, **params):
    return se.Session(path, width=SIZE[0], height=SIZE[1], **params)


def _view(s, sensor=None, seed=0):
    sensor = sensor or s.camera(SIZE, alpha=True)
    return Reshade(s.scene, sensor, [e.shape for e in s.shapes.values()], seed=seed), sensor


def _rendered(s, sensor, seed=0, spp=1):
    return np.array(mi.render(s.scene, sensor=sensor, spp=spp, seed=seed))


def _drag(s):
    a = s.pick(28, 20)
    b = s.pick(40, 28, nearest=True, shape=a.shape)
    s.drag(a.point, b.point, shape=a.shape)


@pytest.mark.parametrize("seed", [0, 7])
def test_a_reshaded_frame_is_mi_render_bit_for_bit_before_and_after_edits(seed):
    s = _session()
    view, sensor = _view(s, seed=seed)
    assert view.count > 0.2 * SIZE[0] * SIZE[1]  # the sphere's pixels are shaded again
    shaded = np.array(view.shade()).reshape(SIZE[1], SIZE[0], 4)
    np.testing.assert_array_equal(shaded, _rendered(s, sensor, seed))
    before = shaded
    _drag(s)  # the view was traced before the edit: only the BSDF is evaluated again
    shaded = np.array(view.shade()).reshape(SIZE[1], SIZE[0], 4)
    np.testing.assert_array_equal(shaded, _rendered(s, sensor, seed))
    assert np.abs(shaded - before).max() > 0.05  # the edit shows
    s.undo()
    np.testing.assert_array_equal(np.array(view.shade()).reshape(before.shape), before)


def test_the_analytic_sphere_reshades_as_it_renders(tmp_path):
    # Mitsuba's `sphere`: the lookup is evaluated per shading point from the edit buffer the
    # Session writes; the cached hits read the newest one.
    scene = tmp_path / "ball.xml"
    scene.write_text(SPHERE_XML.read_text().replace(
        '<shape type="ply" id="sphere">\n        <string name="filename"'
        ' value="meshes/uvsphere.ply"/>', '<shape type="sphere" id="ball">'))
    s = se.Session(scene, width=SIZE[0], height=SIZE[1])
    assert s.default_shape == "ball"
    view, sensor = _view(s)
    before = np.array(view.shade())
    _drag(s)
    shaded = np.array(view.shade()).reshape(SIZE[1], SIZE[0], 4)
    np.testing.assert_array_equal(shaded, _rendered(s, sensor))
    assert np.abs(shaded.ravel() - before).max() > 0.05


def test_frame_bytes_are_the_editors_srgb_of_shade():
    s = _session()
    view, sensor = _view(s)
    _drag(s)
    back = (0.03, 0.2, 0.5)
    want = srgb_frame(view.shade(), 1, SIZE, back)
    got = view.frame(back)
    assert got.shape == (SIZE[1], SIZE[0], 4) and got.dtype == np.uint8
    np.testing.assert_array_equal(got, want)
    assert (got[..., 3] == 255).all()
    np.testing.assert_array_equal(view.frame(0.0), srgb_frame(view.shade(), 1, SIZE, 0.0))


def test_the_paper_scenes_integrator_is_supported_and_path_tracing_is_not():
    s = _session()
    assert supports(s.scene)
    assert direct_settings(s.scene.integrator()) == {
        "emitter_samples": 1, "bsdf_samples": 0, "hide_emitters": False}
    assert not supports(_session(ROOT / "scenes" / "sphere_area.xml").scene)
    settings = direct_settings(mi.load_dict({"type": "direct", "emitter_samples": 3,
                                             "bsdf_samples": 2}))
    assert settings["emitter_samples"] == 3 and settings["bsdf_samples"] == 2


def _area_scene(tmp_path, hide_emitters=False):
    """The sphere under a small area light and a dim environment, rendered by ``direct``
    with MIS (one emitter and one BSDF sample), plus an unedited diffuse floor."""
    mesh = ROOT / "scenes" / "meshes" / "uvsphere.ply"
    xml = tmp_path / "area.xml"
    xml.write_text(f"""<scene version="3.0.0">
    <integrator type="direct">
        <boolean name="hide_emitters" value="{str(hide_emitters).lower()}"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, -5, 1.5" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="24"/>
            <rfilter type="box"/></film>
    </sensor>
    <shape type="ply" id="ball"><string name="filename" value="{mesh}"/>
        <bsdf type="shadeedit"><string name="normalization" value="energy"/></bsdf></shape>
    <shape type="rectangle" id="floor">
        <transform name="to_world"><scale value="4"/><translate z="-1"/></transform>
        <bsdf type="diffuse"/></shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.8"/><rotate x="1" angle="180"/>
            <translate x="1" y="-1" z="3"/></transform>
        <emitter type="area"><rgb name="radiance" value="8"/></emitter></shape>
    <emitter type="constant"><rgb name="radiance" value="0.1"/></emitter>
</scene>""")
    return se.Session(xml)


@pytest.mark.parametrize("hide_emitters", [False, True])
def test_under_mis_the_reshaded_frames_average_to_what_direct_renders(tmp_path, hide_emitters):
    s = _area_scene(tmp_path, hide_emitters)
    sensor = s.camera((32, 24), alpha=True)
    _drag_centre(s)
    n = 256
    mean = sum(np.array(_view(s, sensor, seed=k)[0].shade(), np.float64)
               for k in range(n)) / n
    mean = mean.reshape(24, 32, 4)
    want = _rendered(s, sensor, seed=1, spp=4096).astype(np.float64)
    # Coverage and radiance agree to the noise of the estimates: no bias (the error of the
    # image's mean), and per pixel the noise of 256 samples with one light sample each (it
    # halves with 4x the samples: 12%, 5.4%, 2.9% at 64, 256, 1024 frames; two renders of
    # 4096 spp differ by 1.2%). Edge pixels are partly covered (random sample positions).
    assert np.abs(mean[..., 3] - want[..., 3]).max() < 0.15
    rgb, want_rgb = mean[..., :3], want[..., :3]
    assert abs(rgb.mean() - want_rgb.mean()) < 0.015 * want_rgb.mean()
    assert np.abs(rgb - want_rgb).mean() < 0.08 * want_rgb.mean()
    if hide_emitters:  # the light and the environment are not seen directly
        assert (mean[..., 3] == 0).sum() > 0


def _drag_centre(s):
    a = s.pick(16, 12)
    b = s.pick(19, 10, nearest=True, shape=a.shape)
    s.drag(a.point, b.point, shape=a.shape, radius=0.6)


@pytest.mark.parametrize("editable", [True, False])
def test_any_direct_scene_reshades_as_direct_renders_without_bsdf_samples(tmp_path, editable):
    # An area light, an environment, an unedited diffuse floor: the one sample per pixel is
    # that of Mitsuba's direct integrator told to sample the lights alone, number for number.
    s = _area_scene(tmp_path)
    sensor = s.camera((32, 24), alpha=True)
    view = Reshade(s.scene, sensor, [e.shape for e in s.shapes.values()] if editable else [],
                   seed=3)
    assert (view.count > 0) == editable
    _drag_centre(s)
    lights_only = mi.load_dict({"type": "direct", "bsdf_samples": 0})
    want = np.array(mi.render(s.scene, sensor=sensor, spp=1, seed=3, integrator=lights_only))
    shaded = np.array(view.shade()).reshape(want.shape)
    if editable:
        np.testing.assert_allclose(shaded, want, rtol=1e-6, atol=1e-7)
    else:  # the frame kept its first shading: the drag does not show
        assert np.abs(shaded - want).max() > 0.01


def test_a_film_that_filters_samples_across_pixels_is_refused():
    s = _session()
    sensor = mi.load_dict({"type": "perspective", "film": {
        "type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "gaussian"}}})
    with pytest.raises(ShadeEditError, match="box-filtered"):
        Reshade(s.scene, sensor, [])


def test_a_view_is_traced_in_a_few_kernels_not_one_per_field():
    # Gathering the edited pixels from unevaluated hits once ran a kernel (a ray trace) per
    # field of the SurfaceInteraction: ~45 launches, 300 ms at the start of every drag.
    from mi_shadeedit.kernels import KernelLog

    s = _session()
    sensor = s.camera(SIZE, alpha=True)
    Reshade(s.scene, sensor, [e.shape for e in s.shapes.values()])  # compiled once
    with KernelLog() as log:
        Reshade(s.scene, sensor, [e.shape for e in s.shapes.values()])
    assert log.launches <= 8, log.summary()  # 6 here: the trace, the compaction, the gathers
