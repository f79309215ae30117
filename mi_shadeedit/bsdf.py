r"""The ``shadeedit`` BSDF: Phong + Lambert (equation 3) with the normal and position looked up.

This is the plugin layer. It holds no shape state: edits reach it as per-vertex data on each
mesh it shades, two 3-channel attributes in *world* space written by the Session,

- ``vertex_shadeedit_normal``: the surface normal at the vertex's lookup point L(X), and
- ``vertex_shadeedit_position``: L(X) itself (the paper's "position vector stored at the
  looked-up place"),

so one material may serve any number of shapes (``<ref>``). Mitsuba's analytic ``sphere`` has
no vertices: there the Session registers the edit stack with the material
(:func:`set_analytic_edits`) and the lookup is evaluated exactly per shading point.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from .buffers import dr_table
from .errors import ShadeEditError

#: Mesh attributes holding, per vertex, the looked-up normal and position (world space).
NORMAL_ATTRIBUTE = "vertex_shadeedit_normal"
POSITION_ATTRIBUTE = "vertex_shadeedit_position"
#: Face attribute: 0 on a triangle no edit touches (it shows exactly its own shading), 1 where
#: the two vertex attributes are interpolated across it, and 2 + k where the lookup comes from
#: the k-th sample lattice of the material's tables (:meth:`ShadeEditBSDF.set_lattices`).
EDITED_ATTRIBUTE = "face_shadeedit_edited"
#: Floats per lattice record: resolution R, first sample, squared jump threshold, then the
#: world-space corner v0 and the two dual edge vectors g1, g2 (b1 = g1 . (p - v0)).
LATTICE_RECORD = 12
#: Floats per lattice sample: the looked-up world normal (unit) and world position.
LATTICE_SAMPLE = 6
#: Sample normals less alike than this (cosine) meet at a crease: the nearest one is shown
#: (:data:`mi_shadeedit.edits.lattice.JUMP_ANGLE`, 20 degrees).
JUMP_COS = 0.9396926207859084
NORMALIZATIONS = ("paper", "energy")
#: Where the view direction of equation (3) starts: the looked-up position (the paper's) or
#: the true surface point.
VIEWS = ("lookup", "true")


def phong_lambert(n, wi, wo, kd, ks, exponent, normalization: str = "paper"):
    r"""Equation (3): :math:`I = k_s I_i \cos^n\gamma + k_d I_i \cos\alpha`, per unit irradiance.

    All vectors are unit and in one frame: ``n`` the (looked-up) normal, ``wi`` towards the
    viewer, ``wo`` towards the light. :math:`\alpha` is the angle between ``n`` and the light,
    :math:`\gamma` the angle between the viewer and the light mirrored about ``n``; the
    highlight needs the light in front of ``n``. ``energy`` normalisation returns
    :math:`(k_d/\pi + k_s \frac{n+2}{2\pi}\cos^n\gamma)\cos\alpha` instead.
    """
    cos_alpha = dr.dot(n, wo)
    mirrored = 2 * cos_alpha * n - wo
    cos_gamma = dr.maximum(dr.dot(mirrored, wi), 0)
    lit = cos_alpha > 0
    cos_alpha = dr.maximum(cos_alpha, 0)
    spec = dr.select(lit & (cos_gamma > 0), dr.power(cos_gamma, exponent), 0)
    if normalization == "paper":
        return kd * cos_alpha + ks * spec
    return (kd * dr.inv_pi + ks * ((exponent + 2) * dr.inv_two_pi) * spec) * cos_alpha


def _define_class():
    """Define the plugin class for the active variant (``mi.BSDF`` differs per variant)."""

    class ShadeEditBSDF(mi.BSDF):
        r"""
        .. _bsdf-shadeedit:

        Shading-edit Phong + Lambert (:monosp:`shadeedit`)
        ---------------------------------------------------

        .. pluginparameters::

         * - kd
           - |spectrum| or |float|
           - Diffuse coefficient :math:`k_d`. (Default: 0.6)

         * - ks
           - |spectrum| or |float|
           - Specular coefficient :math:`k_s`. (Default: 0.4)

         * - exponent
           - |float|
           - Phong exponent :math:`n`. (Default: 30)

         * - normalization
           - |string|
           - ``paper``: the value is equation (3) exactly,
             :math:`k_d \cos\alpha + k_s \cos^n\gamma`, so a pixel is irradiance times that.
             ``energy``: :math:`(k_d/\pi + k_s (n+2)/(2\pi) \cos^n\gamma) \cos\alpha`, a physical
             material for any light and global illumination. (Default: ``paper``)

         * - view
           - |string|
           - Where the view direction starts: ``lookup``, the looked-up position L(X) (the
             paper's: from the same camera, B then shows exactly what A showed), or ``true``,
             the shaded point X itself. (Default: ``lookup``)

        On a mesh carrying ``vertex_shadeedit_normal`` and ``vertex_shadeedit_position``
        (3 channels each, world space, written by the Session), the shading normal is the
        interpolated looked-up normal :math:`n_L`; :math:`\alpha` is the angle between it and
        the light, :math:`\gamma` the angle between the view direction and the light mirrored
        about it. Any other shape is shaded with its own normal, unless the Session registered
        an analytic lookup for it (Mitsuba's ``sphere``). The light geometry (directions,
        visibility, the hemisphere test) stays that of the true surface. Sampling mixes a
        cosine lobe about :math:`n_L` with a cos^n lobe about the view mirrored at it, in
        proportion to the energy of each term, and puts no mass where the value is zero.
        Samples that fall below the true surface (an edited :math:`n_L` tilts both lobes
        there) are mirrored back above it, so the diffuse lobe wastes none at any tilt.

        .. tabs::

            .. code-tab:: xml

                <bsdf type="shadeedit">
                    <float name="kd" value="0.6"/>
                    <float name="ks" value="0.4"/>
                    <float name="exponent" value="30"/>
                    <string name="normalization" value="paper"/>
                </bsdf>

            .. code-tab:: python

                'type': 'shadeedit',
                'kd': 0.6, 'ks': 0.4, 'exponent': 30, 'normalization': 'paper'

        Register the plugin first, in the variant you render with:
        ``import mi_shadeedit; mi_shadeedit.register()``, and load scenes with
        ``parallel=False`` (or ``mi_shadeedit.load_file``): Mitsuba's parallel loader runs a
        Python plugin's constructor on a worker thread, which is not safe.
        """

        def __init__(self, props: mi.Properties):
            mi.BSDF.__init__(self, props)
            self.kd = mi.Color3f(_spectrum(props, "kd", 0.6))
            self.ks = mi.Color3f(_spectrum(props, "ks", 0.4))
            exponent = props.get("exponent", 30.0)
            if not (isinstance(exponent, (int, float)) and 0 <= exponent < float("inf")):
                raise ShadeEditError(f"shadeedit: exponent must be a number >= 0, got {exponent}")
            self.exponent = mi.Float(exponent)
            self.normalization = _option(props, "normalization", NORMALIZATIONS)
            self.view = _option(props, "view", VIEWS)
            for name in ("surface", "center", "radius", "resolution", "to_world"):
                if name in props:  # parameters of the sphere-only plugin: now per-vertex data
                    raise ShadeEditError(
                        f"shadeedit: parameter {name!r} is no longer used: the Session derives"
                        " each shape's surface from the shape itself; remove it")
            for name in ("kd", "ks", "exponent"):
                dr.make_opaque(getattr(self, name))
            #: Per-shading-point lookups for shapes without vertices (set by the Session).
            self.analytic: list = []
            self.set_lattices(np.zeros((0, LATTICE_RECORD)), np.zeros((0, LATTICE_SAMPLE)))
            self.m_components = [
                mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide,
                mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide,
            ]
            self.m_flags = self.m_components[0] | self.m_components[1]

        # ------------------------------------------------------------ shading
        def shading(self, si: mi.SurfaceInteraction3f, active: mi.Bool):
            """The looked-up normal n_L and the view direction, in the local shading frame.

            Without edit data on the shape: the shape's own normal and ``si.wi``.
            """
            # A mesh without the face flag (attributes added by hand) counts as edited all over.
            edited = active & si.shape.has_attribute(NORMAL_ATTRIBUTE, active)
            flagged = edited & si.shape.has_attribute(EDITED_ATTRIBUTE, active)
            flag = si.shape.eval_attribute_1(EDITED_ATTRIBUTE, si, flagged)
            edited &= ~flagged | (flag > 0)

            refined = edited & flagged & (flag > 1.5)

            def looked_up(si, edited, refined):
                vertex = edited & ~refined
                n = mi.Vector3f(si.shape.eval_attribute_3(NORMAL_ATTRIBUTE, si, vertex))
                p = mi.Point3f(si.shape.eval_attribute_3(POSITION_ATTRIBUTE, si, vertex))
                n_l, p_l = dr.if_stmt(
                    args=(si, flag, refined), cond=refined, true_fn=self._lattice_lookup,
                    false_fn=lambda si, flag, refined: (mi.Vector3f(0), mi.Point3f(0)),
                    label="shadeedit_lattice")
                return dr.select(refined, n_l, n), dr.select(refined, p_l, p)

            # Packets on unedited triangles skip the six interpolated reads altogether.
            n_world, p_world = dr.if_stmt(
                args=(si, edited, refined), cond=edited, true_fn=looked_up,
                false_fn=lambda si, edited, refined: (mi.Vector3f(0), mi.Point3f(si.p)),
                label="shadeedit_lookup")
            for entry in self.analytic:
                on, n_a, p_a = entry.lookup(si, active)
                edited |= on
                n_world = dr.select(on, n_a, n_world)
                p_world = dr.select(on, p_a, p_world)
            edited &= dr.squared_norm(n_world) > 0
            n = dr.select(edited, si.to_local(dr.normalize(n_world)), mi.Vector3f(0, 0, 1))
            if self.view == "true":
                return n, si.wi
            # The eye is where the ray that found X started; look at it from L(X).
            eye = si.p + si.to_world(si.wi) * si.t
            to_eye = eye - p_world
            edited &= dr.squared_norm(to_eye) > 0
            wi = dr.select(edited, si.to_local(dr.normalize(to_eye)), si.wi)
            return n, wi

        def set_lattices(self, records: np.ndarray, samples: np.ndarray) -> None:
            """The sample lattices of every shape using this material (the Session's).

            ``records``: ``(K, LATTICE_RECORD)``; ``samples``: ``(S, LATTICE_SAMPLE)``. A
            triangle whose face flag is 2 + k reads record k.
            """
            # Never empty, and never all equal (Dr.Jit would make a constant of it).
            pad = np.arange(1, LATTICE_RECORD + 1, dtype=np.float32)[None]
            # The old tables go first: at a million samples each is 27 MB.
            self._records = self._samples = None
            self._records = dr_table(records, pad)
            self._samples = dr_table(samples, pad[:, :LATTICE_SAMPLE])

        def _lattice_lookup(self, si, flag, active):
            """The looked-up world normal and position from the triangle's sample lattice.

            The point's barycentrics from the record's dual edges, its sub-triangle and
            weights (:func:`mi_shadeedit.edits.lattice.locate`), three samples blended, or
            the nearest of them where they lie further apart than the record's jump
            threshold (:mod:`mi_shadeedit.edits.lattice`).
            """
            rec = mi.UInt32(dr.maximum(flag - 2, 0)) * LATTICE_RECORD

            def field(i):
                return dr.gather(mi.Float, self._records, rec + i, active)

            res, first, jump2 = field(0), mi.UInt32(field(1)), field(2)
            v0 = mi.Point3f(field(3), field(4), field(5))
            g1 = mi.Vector3f(field(6), field(7), field(8))
            g2 = mi.Vector3f(field(9), field(10), field(11))
            d = si.p - v0
            b1 = dr.clip(dr.dot(g1, d), 0, 1)
            b2 = dr.clip(dr.dot(g2, d), 0, 1)
            s1, s2 = b1 * res, b2 * res
            r = mi.Int32(res)
            i = dr.clip(mi.Int32(dr.floor(s1)), 0, r - 1)
            j = dr.clip(mi.Int32(dr.floor(s2)), 0, r - 1)
            i = dr.select(i + j > r - 1, dr.maximum(r - 1 - j, 0), i)
            f1, f2 = s1 - mi.Float(i), s2 - mi.Float(j)
            # No upper sub-triangle in the last row (a point a rounding past the far edge).
            upper = (f1 + f2 > 1) & (i + j < r - 1)

            def at(i, j):
                return mi.UInt32(j * (r + 1) - (j * (j - 1)) // 2 + i)

            c0 = dr.select(upper, at(i + 1, j + 1), at(i, j))
            c1 = dr.select(upper, at(i, j + 1), at(i + 1, j))
            c2 = dr.select(upper, at(i + 1, j), at(i, j + 1))
            w0 = dr.clip(dr.select(upper, f1 + f2 - 1, 1 - f1 - f2), 0, 1)
            w1 = dr.clip(dr.select(upper, 1 - f1, f1), 0, 1)
            w2 = dr.clip(dr.select(upper, 1 - f2, f2), 0, 1)

            def sample(c):
                base = (first + c) * LATTICE_SAMPLE
                v = [dr.gather(mi.Float, self._samples, base + k, active) for k in range(6)]
                return mi.Vector3f(v[0], v[1], v[2]), mi.Point3f(v[3], v[4], v[5])

            (n0, p0), (n1, p1), (n2, p2) = sample(c0), sample(c1), sample(c2)
            spread = dr.maximum(dr.maximum(dr.squared_norm(p1 - p0), dr.squared_norm(p2 - p1)),
                                dr.squared_norm(p0 - p2))
            agree = dr.minimum(dr.minimum(dr.dot(n0, n1), dr.dot(n1, n2)), dr.dot(n2, n0))
            jump = (spread > jump2) | (agree < JUMP_COS)
            n = w0 * n0 + w1 * n1 + w2 * n2
            p = w0 * p0 + w1 * p1 + w2 * p2
            near0 = (w0 >= w1) & (w0 >= w2)
            near1 = ~near0 & (w1 >= w2)
            n_near = dr.select(near0, n0, dr.select(near1, n1, n2))
            p_near = dr.select(near0, p0, dr.select(near1, p1, p2))
            return dr.select(jump, n_near, n), dr.select(jump, p_near, p)

        def _above(self, si, wo):
            """Both directions above the true surface (the light geometry is not edited)."""
            return (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)

        def _lit(self, n, si, wo, active):
            """Where the value can be non-zero: above the true surface and in front of n_L."""
            return active & self._above(si, wo) & (dr.dot(n, wo) > 0)

        def _value(self, ctx, n, wi, si, wo, active):
            """BSDF x cosine for the looked-up normal ``n`` and view ``wi`` (local frame)."""
            kd = self.kd if ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0) else 0
            ks = self.ks if ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 1) else 0
            value = phong_lambert(n, wi, wo, kd, ks, self.exponent, self.normalization)
            return dr.select(self._lit(n, si, wo, active), value, 0)

        def _specular_probability(self, ctx) -> mi.Float:
            """Share of samples drawn from the Phong lobe: its share of the reflected energy.

            The diffuse term reflects kd; the specular one ks (``energy``) or ks 2/(n+1)
            (``paper``, where cos^n carries no normalisation).
            """
            kd, ks = dr.mean(self.kd), dr.mean(self.ks)
            if self.normalization == "paper":
                ks = ks * 2 / (self.exponent + 1)
            # Masked components count as black (a Dr.Jit zero: no Python 0 / 0 if both are).
            if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0):
                kd = mi.Float(0)
            if not ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 1):
                ks = mi.Float(0)
            return dr.select(kd + ks > 0, ks / (kd + ks), 0)

        def _pdf(self, ctx, n, wi, wo, value):
            """Mixture of a cosine lobe about n and a cos^n lobe about the mirrored view, folded.

            :meth:`sample` mirrors directions below the true surface up, so the density at
            ``wo`` adds that at its mirror image below. It is zero wherever ``value`` (the
            BSDF value at ``wo``) is zero: samples drawn there have zero weight and pdf()
            must not count them (Mitsuba's convention; its chi2 test checks it).
            """
            p_spec = self._specular_probability(ctx)
            mirrored = 2 * dr.dot(n, wi) * n - wi

            def density(v):
                cos_lobe = dr.maximum(dr.dot(v, mirrored), 0)
                lobe = (self.exponent + 1) * dr.inv_two_pi * dr.power(cos_lobe, self.exponent)
                lobe = dr.select(cos_lobe > 0, lobe, 0)
                cosine = dr.maximum(dr.dot(n, v), 0) * dr.inv_pi
                return (1 - p_spec) * cosine + p_spec * lobe

            # With n = z and ks = 0 the folded term is exactly 0 above the surface: the pdf
            # is that of Mitsuba's `diffuse`, bit for bit.
            pdf = density(wo) + density(mi.Vector3f(wo.x, wo.y, -wo.z))
            return dr.select(dr.any(value > 0), pdf, 0)

        def eval(self, ctx, si, wo, active=True):
            n, wi = self.shading(si, active)
            return self._value(ctx, n, wi, si, wo, active)

        def pdf(self, ctx, si, wo, active=True):
            n, wi = self.shading(si, active)
            return self._pdf(ctx, n, wi, wo, self._value(ctx, n, wi, si, wo, active))

        def eval_pdf(self, ctx, si, wo, active=True):
            n, wi = self.shading(si, active)
            value = self._value(ctx, n, wi, si, wo, active)
            return value, self._pdf(ctx, n, wi, wo, value)

        def sample(self, ctx, si, sample1, sample2, active=True):
            n, wi = self.shading(si, active)
            # Diffuse: cosine-weighted about n. With n = z (no edit) the frame is the identity,
            # so the directions are exactly those of Mitsuba's `diffuse` (same numbers).
            diffuse = mi.Frame3f(n).to_world(mi.warp.square_to_cosine_hemisphere(sample2))
            # Specular: cos^n about the view mirrored at n (gamma is symmetric in wi, wo).
            cos_t = dr.power(sample2.x, 1 / (self.exponent + 1))
            sin_t = dr.safe_sqrt(1 - cos_t * cos_t)
            sin_p, cos_p = dr.sincos(dr.two_pi * sample2.y)
            mirrored = 2 * dr.dot(n, wi) * n - wi
            lobe = mi.Frame3f(mirrored).to_world(
                mi.Vector3f(sin_t * cos_p, sin_t * sin_p, cos_t))
            glossy = sample1 < self._specular_probability(ctx)
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = dr.select(glossy, lobe, diffuse)
            # An edited n tilts both lobes below the true surface, where the value is zero.
            # Mirror those directions up instead of wasting them: for n.z >= 0 the image is
            # still in front of n (n . w' = n . w - 2 n.z w.z > n . w), where the diffuse
            # term is non-zero. With n = z cosine samples are never below: the same numbers.
            bs.wo.z = dr.abs(bs.wo.z)
            value = self._value(ctx, n, wi, si, bs.wo, active)
            bs.pdf = self._pdf(ctx, n, wi, bs.wo, value)
            bs.eta = 1.0
            bs.sampled_type = dr.select(glossy, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                        mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
            bs.sampled_component = dr.select(glossy, mi.UInt32(1), mi.UInt32(0))
            return bs, dr.select(bs.pdf > 0, value / bs.pdf, 0)

        def eval_diffuse_reflectance(self, si, active=True):
            return self.kd

        # ---------------------------------------------------------- parameters
        def traverse(self, callback):
            callback.put("kd", self.kd, mi.ParamFlags.Differentiable)
            callback.put("ks", self.ks, mi.ParamFlags.Differentiable)
            callback.put("exponent", self.exponent, mi.ParamFlags.Differentiable)

        def parameters_changed(self, keys):
            for name in ("kd", "ks", "exponent"):
                dr.make_opaque(getattr(self, name))

        def to_string(self):
            return (
                f"ShadeEditBSDF[kd={self.kd}, ks={self.ks}, exponent={self.exponent},"
                f" normalization={self.normalization}, view={self.view}]"
            )

    return ShadeEditBSDF


_classes: dict[str, type] = {}


def bsdf_class() -> type:
    """The ``shadeedit`` plugin class of the active variant."""
    variant = mi.variant()
    if variant is None:
        raise ShadeEditError("no Mitsuba variant is active; call mi_shadeedit.register() first")
    if variant not in _classes:
        _classes[variant] = _define_class()
    return _classes[variant]


def __getattr__(name):
    if name == "ShadeEditBSDF":
        return bsdf_class()
    raise AttributeError(name)


def _spectrum(props: mi.Properties, name: str, default: float):
    """A non-negative colour from a float or rgb property."""
    value = props.get(name, default)
    try:
        color = mi.ScalarColor3f(value)
    except TypeError:
        raise ShadeEditError(f"shadeedit: {name} must be a float or an rgb value") from None
    values = np.array(color, dtype=np.float64)
    if not (np.isfinite(values).all() and (values >= 0).all()):
        raise ShadeEditError(f"shadeedit: {name} must be finite and >= 0, got {values.tolist()}")
    return color


def _option(props: mi.Properties, name: str, options: tuple[str, ...]) -> str:
    """A string property that must be one of ``options`` (the first is the default)."""
    value = props.get(name, options[0])
    if value not in options:
        raise ShadeEditError(
            f"shadeedit: unknown {name} {value!r}; use one of {', '.join(options)}")
    return value


_registered: set[str] = set()


def register() -> None:
    """Register ``shadeedit`` in the active variant (idempotent)."""
    variant = mi.variant()
    if variant in _registered:
        return
    cls = bsdf_class()
    mi.register_bsdf("shadeedit", lambda props: cls(props))
    _registered.add(variant)
