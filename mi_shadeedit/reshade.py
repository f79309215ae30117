"""Drag frames by re-shading: the primary hits and light samples of a view, kept while it edits.

An edit changes what the ``shadeedit`` BSDF returns and nothing else: while the camera stays,
the rays from the camera, what they hit, the light samples at the hits and whether the lights
see them (shadows) are the same from one pointer move to the next. :class:`Reshade` traces
them once for a view and then, per frame, only evaluates the BSDF again on the pixels that see
an editable shape, with the mesh attributes (or analytic lookups) the Session wrote last.

For a scene rendered with Mitsuba's ``direct`` integrator the frame is the integrator's own
estimator at one sample per pixel with emitter sampling only (``emitter_samples`` light
samples, ``bsdf_samples`` none): the same image as ``mi.render(scene, sensor, spp=1, seed)``
where the scene's integrator samples the same way (tests/test_reshade.py), and an unbiased
estimate of it otherwise, so a frame refined with ``mi.render`` converges to the same image.
For other integrators it is direct light alone: the editor then renders instead
(:func:`supports`).

Per frame this is one Dr.Jit kernel over the edited shape's pixels (a few milliseconds at
384x384 on two cores) instead of a ray traced, a light sampled and a shadow ray cast per pixel.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from .errors import ShadeEditError
from .frames import composite, pack, to_numpy


def direct_settings(integrator: mi.Integrator) -> dict | None:
    """The ``direct`` integrator's settings (``emitter_samples``, ``bsdf_samples``,
    ``hide_emitters``), or None if ``integrator`` is another one (or None)."""
    if integrator is None or integrator.class_name() != "DirectIntegrator":
        return None
    settings = {"emitter_samples": 1, "bsdf_samples": 1}
    for line in str(integrator).splitlines():  # "  emitter_samples = 1," (its to_string)
        name, _, value = line.strip().rstrip(",").partition(" = ")
        if name in settings and value.isdigit():
            settings[name] = int(value)
    settings["hide_emitters"] = bool(getattr(integrator, "hide_emitters", False))
    return settings


def supports(scene: mi.Scene) -> bool:
    """Whether :class:`Reshade` frames estimate what ``mi.render`` renders: the scene's
    integrator is ``direct``."""
    return direct_settings(scene.integrator()) is not None


class Reshade:
    """One view's primary hits and light samples, re-shaded after every edit.

    Parameters
    ----------
    scene
        A loaded scene.
    sensor
        The view (a perspective sensor with a box filter, as ``Session.camera`` makes; an RGBA
        film adds coverage, as ``mi.render`` records it).
    shapes
        The Mitsuba shapes whose shading an edit changes (the Session's editable ones): only
        their pixels are shaded again.
    seed
        Seed of the sampler, as ``mi.render``'s.

    Examples
    --------
    >>> view = Reshade(session.scene, sensor, [s.shape for s in session.shapes.values()])
    >>> session.drag(a, b)
    >>> rgba = view.shade()  # the film's values, flat (H * W * channels)
    """

    def __init__(self, scene: mi.Scene, sensor: mi.Sensor, shapes, seed: int = 0):
        settings = direct_settings(scene.integrator()) or {
            "emitter_samples": 1, "bsdf_samples": 0, "hide_emitters": False}
        film = sensor.film()
        if film.rfilter().class_name() != "BoxFilter":  # one sample, one pixel
            raise ShadeEditError("re-shading needs a box-filtered film, not"
                                 f" {film.rfilter().class_name()}")
        w, h = (int(v) for v in film.crop_size())
        self.sensor = sensor
        self.resolution = (w, h)
        self.channels = 4 if film.base_channels_count() == 4 else 3
        self.emitter_samples = max(1, settings["emitter_samples"])
        # The sample sequence of mi.render at 1 spp (SamplingIntegrator::render_sample, then
        # the direct integrator): pixel offset, emitter samples.
        sampler = sensor.sampler().clone()
        sampler.seed(seed, w * h)
        index = dr.arange(mi.UInt32, w * h)
        pixel = mi.Vector2f(mi.Vector2u(index % w, index // w))
        offset = mi.ScalarVector2f(film.crop_offset())
        scale = 1.0 / mi.ScalarVector2f(w, h)
        position = dr.fma(pixel + sampler.next_2d(), scale, -offset * scale)
        aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
        ray, ray_weight = sensor.sample_ray(sensor.shutter_open(), 0.0, position, aperture)
        si = scene.ray_intersect(ray)
        hit = si.is_valid()

        result = mi.Color3f(0.0)
        if not settings["hide_emitters"]:
            result += si.emitter(scene).eval(si)
        bsdf = si.bsdf(ray)
        edited = mi.Bool(False)
        for shape in shapes:
            edited |= hit & (si.shape == mi.ShapePtr(shape))
        smooth = hit & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
        ctx = mi.BSDFContext()
        # Per light sample: its direction in the local frame and its weight (radiance over
        # pdf, shadowed, with the integrator's weight); the unedited pixels are shaded now.
        samples = []
        for _ in range(self.emitter_samples):
            ds, em_weight = scene.sample_emitter_direction(si, sampler.next_2d(), True, smooth)
            active = smooth & (ds.pdf != 0)
            wo = si.to_local(ds.d)
            weight = dr.select(active, em_weight / self.emitter_samples, 0.0)
            still = active & ~edited
            result += dr.select(still, bsdf.eval(ctx, si, wo, still) * weight, 0.0)
            samples.append((wo, weight))
        result *= ray_weight
        samples = [(wo, weight * ray_weight) for wo, weight in samples]
        # All of it in one kernel: gathers from unevaluated values would evaluate each
        # source (each field of si) in a kernel of its own, tracing the rays again each time.
        dr.eval(si, hit, edited, result, samples)

        # The edited pixels, compacted: per frame only they are shaded.
        self._index = dr.compress(edited)
        self.count = dr.width(self._index)
        take = lambda value: dr.gather(type(value), value, self._index)  # noqa: E731
        self._si = take(si)
        self._samples = [(take(wo), take(weight)) for wo, weight in samples]
        self._base = take(result)
        self._pixels = self._film(result, hit)  # coverage: what mi.render records
        self._static, self._static_key = None, None  # the unedited pixels' sRGB bytes
        dr.eval(self._pixels, self._index, self._si, self._samples, self._base)

    def _film(self, rgb, valid) -> mi.Float:
        """Flat film values ``(H * W * channels)``: RGB, and coverage if the film has it."""
        channels = [rgb.x, rgb.y, rgb.z]
        if self.channels == 4:
            channels.append(dr.select(valid, mi.Float(1.0), 0.0))
        n = self.resolution[0] * self.resolution[1]
        out = dr.zeros(mi.Float, n * self.channels)
        index = dr.arange(mi.UInt32, n) * self.channels
        for c, value in enumerate(channels):
            dr.scatter(out, mi.Float(value), index + c)
        return out

    def _edited(self) -> mi.Color3f:
        """Radiance of the edited pixels (in the order of ``_index``), shaded now."""
        si = self._si
        bsdf = si.bsdf()
        ctx = mi.BSDFContext()
        rgb = mi.Color3f(self._base)
        for wo, weight in self._samples:
            rgb += bsdf.eval(ctx, si, wo) * weight
        return rgb

    def shade(self) -> mi.Float:
        """The frame as the scene is now: flat film values (H * W * channels), a Dr.Jit Float.

        Only the BSDF is evaluated again, on the pixels of the editable shapes; everything
        else is what the view traced when it was made.
        """
        if self.count == 0:
            return self._pixels
        rgb = self._edited()
        out = dr.copy(self._pixels)
        index = self._index * self.channels
        for c in range(3):
            dr.scatter(out, rgb[c], index + c)
        return out

    def frame(self, background=0.0) -> np.ndarray:
        """:meth:`shade`'s frame as sRGB bytes ``(H, W, 4)`` over the linear ``background``
        (as :func:`~mi_shadeedit.frames.srgb_frame` makes them), in one kernel: the other
        pixels' bytes are kept from the first call."""
        key = tuple(np.broadcast_to(np.asarray(background, np.float64).ravel(), (3,)))
        if self._static_key != key:
            w, h = self.resolution
            self._static = pack(composite(self._pixels, dr.arange(mi.UInt32, w * h), 1.0,
                                          key, self.channels))
            dr.eval(self._static)
            self._static_key = key
        if self.count == 0:
            return to_numpy(self._static, self.resolution)
        out = dr.copy(self._static)
        # Edited pixels see a shape: full coverage, no background in them.
        dr.scatter(out, pack(self._edited()), self._index)
        return to_numpy(out, self.resolution)
