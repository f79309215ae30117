r"""The ``shadeedit`` BSDF: Phong + Lambert shading with the normal read from the vertex map.

This is the plugin layer; it depends on geometry only. Edits reach it as data: a 3-channel
vertex attribute ``vertex_lookup`` on the mesh holds each vertex's lookup point L(X).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from .errors import ShadeEditError
from .geometry import Sphere, VertexMap

#: Name of the mesh attribute holding the edited lookup point per vertex (object space).
LOOKUP_ATTRIBUTE = "vertex_lookup"
NORMALIZATIONS = ("paper", "energy")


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

         * - surface
           - |string|
           - The parameterised surface the vertex map samples: ``sphere``. (Default: ``sphere``)

         * - center, radius
           - |point|, |float|
           - The sphere in object space. (Default: origin, 1)

         * - resolution
           - |int|
           - Vertex-map cells along u (v gets half). (Default: 512)

         * - to_world
           - |transform|
           - Object-to-world transform of the shape (for its normals). The ``Session`` sets it
             from the mesh itself. (Default: identity)

        On a mesh carrying the ``vertex_lookup`` attribute (3 channels: the object-space lookup
        point L(X) per vertex, seam-safe because it is a point, not a (u, v) pair), the shading
        normal is the vertex-map normal at :math:`(u, v)(L(X))`; :math:`\alpha` is the angle
        between it and the light, :math:`\gamma` the angle between the view direction and the
        light mirrored about it. Any other shape is shaded with its own normal. The light
        geometry (directions, visibility, the hemisphere test) stays that of the true surface.
        Sampling mixes a cosine-weighted hemisphere with a cos^n lobe about the mirrored view
        direction, in proportion to the energy of each term, so ``direct`` and ``path`` work
        with every emitter and highlights from area and environment lights converge quickly.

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
            self.normalization = props.get("normalization", "paper")
            if self.normalization not in NORMALIZATIONS:
                raise ShadeEditError(
                    f"shadeedit: unknown normalization {self.normalization!r};"
                    f" use one of {', '.join(NORMALIZATIONS)}"
                )
            kind = props.get("surface", "sphere")
            if kind != "sphere":
                raise ShadeEditError(f"shadeedit: unknown surface {kind!r}; use 'sphere'")
            center = props.get("center", mi.ScalarPoint3f(0, 0, 0))
            self.surface = Sphere(tuple(center), props.get("radius", 1.0))
            res = int(props.get("resolution", 512))
            self.vertexmap = VertexMap(self.surface, (res, max(res // 2, 2)))
            to_world = props.get("to_world", mi.ScalarTransform4f())
            self.normal_to_world = mi.Matrix3f(_normal_matrix(to_world))
            for name in ("kd", "ks", "exponent", "normal_to_world"):
                dr.make_opaque(getattr(self, name))

            self.m_components = [
                mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide,
            ]
            self.m_flags = self.m_components[0]

        # ------------------------------------------------------------ shading
        def shading_normal(self, si: mi.SurfaceInteraction3f, active: mi.Bool) -> mi.Vector3f:
            """The looked-up normal in the local shading frame (own normal without an edit)."""
            has_lookup = si.shape.has_attribute(LOOKUP_ATTRIBUTE, active)
            edited = active & has_lookup
            lookup = mi.Point3f(si.shape.eval_attribute_3(LOOKUP_ATTRIBUTE, si, edited))
            n_obj = self.vertexmap.normal(self.surface.to_uv(lookup))
            n_world = dr.normalize(self.normal_to_world @ n_obj)
            n_local = si.to_local(n_world)
            return dr.select(has_lookup, n_local, mi.Vector3f(0, 0, 1))

        def _above(self, si, wo):
            """Both directions above the true surface (the light geometry is not edited)."""
            return (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)

        def _value(self, n, si, wo, active):
            """BSDF x cosine for the looked-up normal ``n`` (local frame)."""
            value = phong_lambert(n, si.wi, wo, self.kd, self.ks, self.exponent,
                                  self.normalization)
            return dr.select(active & self._above(si, wo), value, 0)

        def _specular_probability(self) -> mi.Float:
            """Share of samples drawn from the Phong lobe: its share of the reflected energy.

            The diffuse term reflects kd; the specular one ks (``energy``) or ks 2/(n+1)
            (``paper``, where cos^n carries no normalisation).
            """
            kd, ks = dr.mean(self.kd), dr.mean(self.ks)
            if self.normalization == "paper":
                ks = ks * 2 / (self.exponent + 1)
            return dr.select(kd + ks > 0, ks / (kd + ks), 0)

        def _pdf(self, n, si, wo, active):
            """Mixture of cosine-weighted hemisphere and a cos^n lobe about the mirrored view."""
            p_spec = self._specular_probability()
            mirrored = 2 * dr.dot(n, si.wi) * n - si.wi
            cos_lobe = dr.maximum(dr.dot(wo, mirrored), 0)
            lobe = (self.exponent + 1) * dr.inv_two_pi * dr.power(cos_lobe, self.exponent)
            lobe = dr.select(cos_lobe > 0, lobe, 0)
            pdf = (1 - p_spec) * mi.warp.square_to_cosine_hemisphere_pdf(wo) + p_spec * lobe
            return dr.select(active & self._above(si, wo), pdf, 0)

        def eval(self, ctx, si, wo, active=True):
            if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection):
                return mi.Color3f(0)
            return self._value(self.shading_normal(si, active), si, wo, active)

        def pdf(self, ctx, si, wo, active=True):
            if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection):
                return mi.Float(0)
            return self._pdf(self.shading_normal(si, active), si, wo, active)

        def eval_pdf(self, ctx, si, wo, active=True):
            if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection):
                return mi.Color3f(0), mi.Float(0)
            n = self.shading_normal(si, active)
            return self._value(n, si, wo, active), self._pdf(n, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            bs = dr.zeros(mi.BSDFSample3f)
            if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection):
                return bs, mi.Color3f(0)
            n = self.shading_normal(si, active)
            # Diffuse: cosine-weighted, exactly as Mitsuba's `diffuse` samples (same numbers).
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            # Specular: cos^n about the view mirrored at n (gamma is symmetric in wi, wo).
            cos_t = dr.power(sample2.x, 1 / (self.exponent + 1))
            sin_t = dr.safe_sqrt(1 - cos_t * cos_t)
            sin_p, cos_p = dr.sincos(dr.two_pi * sample2.y)
            mirrored = 2 * dr.dot(n, si.wi) * n - si.wi
            lobe = mi.Frame3f(mirrored).to_world(
                mi.Vector3f(sin_t * cos_p, sin_t * sin_p, cos_t))
            bs.wo = dr.select(sample1 < self._specular_probability(), lobe, wo)
            bs.pdf = self._pdf(n, si, bs.wo, active)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            bs.sampled_component = 0
            ok = bs.pdf > 0
            value = self._value(n, si, bs.wo, active & ok)
            return bs, dr.select(ok, value / bs.pdf, 0)

        def eval_diffuse_reflectance(self, si, active=True):
            return self.kd

        # ---------------------------------------------------------- parameters
        def traverse(self, callback):
            callback.put("kd", self.kd, mi.ParamFlags.Differentiable)
            callback.put("ks", self.ks, mi.ParamFlags.Differentiable)
            callback.put("exponent", self.exponent, mi.ParamFlags.Differentiable)
            callback.put("normal_to_world", self.normal_to_world, mi.ParamFlags.NonDifferentiable)

        def parameters_changed(self, keys):
            for name in ("kd", "ks", "exponent", "normal_to_world"):
                dr.make_opaque(getattr(self, name))

        def to_string(self):
            return (
                f"ShadeEditBSDF[kd={self.kd}, ks={self.ks}, exponent={self.exponent},"
                f" normalization={self.normalization}, surface={self.surface}]"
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


def _normal_matrix(to_world) -> mi.ScalarMatrix3f:
    """Inverse transpose of the linear part: it carries object normals to world normals."""
    m = np.array(to_world.matrix if hasattr(to_world, "matrix") else to_world, dtype=np.float64)
    m = m.reshape(4, 4)[:3, :3]
    if not np.isfinite(m).all() or abs(np.linalg.det(m)) < 1e-12:
        raise ShadeEditError("shadeedit: to_world must be an invertible, finite transform")
    return mi.ScalarMatrix3f(np.linalg.inv(m).T.astype(np.float32))


def set_to_world(bsdf, to_world) -> None:
    """Make ``bsdf`` carry object normals to world normals with ``to_world`` (a 4x4 matrix)."""
    bsdf.normal_to_world = mi.Matrix3f(_normal_matrix(to_world))
    dr.make_opaque(bsdf.normal_to_world)


_registered: set[str] = set()


def register() -> None:
    """Register ``shadeedit`` in the active variant (idempotent)."""
    variant = mi.variant()
    if variant in _registered:
        return
    cls = bsdf_class()
    mi.register_bsdf("shadeedit", lambda props: cls(props))
    _registered.add(variant)


# Mitsuba loads plugins on a thread pool by default. A Python plugin then runs its constructor
# (Dr.Jit textures, kernel launches) on a worker thread while the loader works on others; that
# crashed the interpreter on a CI machine (mitsuba3#457 is the same family). Load serially.
def load_file(path: str, **params) -> mi.Scene:
    """``mi.load_file`` for scenes using ``shadeedit``: serial loading, values as strings."""
    return mi.load_file(str(path), parallel=False, **{k: str(v) for k, v in params.items()})


def load_dict(description: dict) -> object:
    """``mi.load_dict`` for descriptions using ``shadeedit``: serial loading."""
    return mi.load_dict(description, parallel=False)
