r"""L(X) per shading point in Dr.Jit, for analytic surfaces (Mitsuba's ``sphere``).

The same maths as :mod:`.evaluate`, inside the renderer's kernels: a symbolic loop over the
edits, read with ``dr.gather`` from one buffer of typed records (:data:`LAYOUT`), so that a
single compiled kernel serves any number of points, any number of edits and any values. A
SIMD packet of points outside an edit's reach skips that edit (``dr.if_stmt``).

Two warps share the loop, chosen per record by its ``warp`` id (:data:`WARPS`): a drag's
translation, and the tangent-plane map of the highlight operators (:mod:`.operators`), all
four in one formula whose coefficients the host packs (:meth:`.Operator.coefficients`).
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from ..buffers import dr_float
from .weights import KERNELS, weight_dr

#: The warp of a record, by its id: a drag's translation, or an operator's tangent map.
WARPS = ("drag", "tangent")

#: Layout of one edit in the packed buffer: (field, Dr.Jit type, floats). The fields that
#: decide whether an edit reaches X come first, so that the loop reads the rest only there.
#: ``target`` is the kernel's centre (B of a drag, C of an operator); ``source`` is A (drags
#: only); ``normal`` (n at C), ``axis`` (e1) and ``coefficients`` (alpha, beta, gamma,
#: sigma) are the operators' (:func:`tangent_move`).
LAYOUT = (
    ("target", mi.Point3f, 3),
    ("reach2", mi.Float, 1),
    ("warp", mi.UInt32, 1),
    ("source", mi.Point3f, 3),
    ("radius", mi.Float, 1),
    ("kernel", mi.UInt32, 1),
    ("distance", mi.UInt32, 1),
    ("normal", mi.Vector3f, 3),
    ("axis", mi.Vector3f, 3),
    ("coefficients", mi.Vector4f, 4),
)
STRIDE = sum(n for _, _, n in LAYOUT)
_OFFSETS = {}
_offset = 0
for _name, _type, _n in LAYOUT:
    _OFFSETS[_name] = (_offset, _type, _n)
    _offset += _n


def record(edit, surface=None) -> dict:
    """The packed fields of one edit (its kind gives its own: ``Edit.analytic_fields``).

    The reach is the squared radius, a few ulps generous, for ``wendland`` (the Euclidean
    distance bounds the great-circle one, so it serves both) and +inf for ``inverse``. The
    distance id is 0 for a straight distance and 1 along the sphere (``surface`` and
    ``geodesic`` are both the great circle there).
    """
    wendland = edit.kernel == "wendland"
    r2 = np.float32(edit.radius) ** 2 * np.float32(1 + 1e-5) if wendland else np.inf
    distance = edit.distance or getattr(surface, "default_distance", "euclidean")
    fields = dict(edit.analytic_fields(surface))
    fields["warp"] = WARPS.index(fields["warp"])
    return {
        "target": edit.center,
        "reach2": r2,
        "radius": edit.radius,
        "kernel": KERNELS.index(edit.kernel),
        "distance": 0 if distance == "euclidean" else 1,
        **fields,
    }


def pack(edits, surface=None) -> mi.Float:
    """The edits as one flat float32 buffer of :data:`LAYOUT` records.

    One buffer, not a struct of arrays: Dr.Jit turns an array whose entries are all equal
    (every drag ``wendland``, say) into a broadcast scalar whose load alignment it takes from
    the address, and the kernel would then recompile by chance.
    """
    out = np.zeros((len(edits), STRIDE), dtype=np.float32)
    for i, g in enumerate(edits):
        for name, value in record(g, surface).items():
            offset, _, n = _OFFSETS[name]
            out[i, offset:offset + n] = value
    # A tail of distinct values: a single all-zero record is not a uniform buffer either.
    return dr_float(np.concatenate([out.ravel(), np.arange(1, 3, dtype=np.float32)]))


def gather(buf: mi.Float, k: mi.UInt32, name: str):
    """Field ``name`` of drag ``k`` (ids come back as UInt32)."""
    offset, kind, n = _OFFSETS[name]
    values = [dr.gather(mi.Float, buf, k * STRIDE + offset + i) for i in range(n)]
    if kind is mi.UInt32:
        return mi.UInt32(values[0])
    return kind(*values) if n > 1 else values[0]


@dataclass
class DragSources:
    """The fields of a drag read only where it reaches."""

    source: mi.Point3f
    radius: mi.Float
    kernel: mi.UInt32
    distance: mi.UInt32

    @classmethod
    def gather(cls, buf: mi.Float, k: mi.UInt32) -> DragSources:
        return cls(*(gather(buf, k, name) for name in ("source", "radius", "kernel", "distance")))


def _distance(x, b, distance_id, surface):
    euclid = dr.norm(x - b)
    if hasattr(surface, "geodesic_dr"):
        return dr.select(distance_id == 1, surface.geodesic_dr(b, x), euclid)
    return euclid


def warp(x, b, g: DragSources, surface) -> mi.Point3f:
    r""":math:`W(X) = \mathrm{proj}(X + w(d(X, B))(A - B))`; X itself where it does not move."""
    w = weight_dr(g.kernel, _distance(x, b, g.distance, surface), g.radius)
    step = mi.Vector3f(w * (g.source - b))
    return dr.select(dr.any(step != 0), surface.project_dr(x + step, x), x)


@dataclass
class TangentSources:
    """The fields of an operator read only where it reaches (see :func:`tangent_move`)."""

    normal: mi.Vector3f
    axis: mi.Vector3f
    coefficients: mi.Vector4f
    radius: mi.Float
    kernel: mi.UInt32
    distance: mi.UInt32

    @classmethod
    def gather(cls, buf: mi.Float, k: mi.UInt32) -> TangentSources:
        return cls(*(gather(buf, k, name) for name in
                     ("normal", "axis", "coefficients", "radius", "kernel", "distance")))


def tangent_move(x, c, t: TangentSources) -> mi.Vector3f:
    r"""T(X) - X = M(q) - q of an operator about C (:mod:`.operators`), all kinds in one form.

    .. math:: q = r - (n \cdot r)\,n, \quad r = X - C, \qquad
              M(q) = \big(\alpha + \sigma(\lVert q\rVert_\infty / \lVert q\rVert_2 - 1)\big)\,q
              + \beta\,(n \times q) - \gamma\,\mathrm{sgn}(e_1 \cdot q)\,e_1

    with :math:`\lVert q\rVert_\infty = \max(|e_1 \cdot q|, |e_2 \cdot q|)`,
    :math:`e_2 = n \times e_1`: scale (1/s, 0, 0, 0), rotate (cos θ, -sin θ, 0, 0), split
    (1, 0, δ/2, 0), square (1, 0, 0, σ).
    """
    n, e1 = t.normal, t.axis
    alpha, beta, gamma, sigma = (t.coefficients[i] for i in range(4))
    r = mi.Vector3f(x - c)
    q = r - dr.dot(r, n) * n
    a, b = dr.dot(q, e1), dr.dot(q, dr.cross(n, e1))
    l2 = dr.norm(q)
    ratio = dr.select(l2 > 0, dr.maximum(dr.abs(a), dr.abs(b)) / l2, 1.0)
    sign_a = dr.select(a > 0, 1.0, dr.select(a < 0, -1.0, 0.0))
    m = (alpha + sigma * (ratio - 1)) * q + beta * dr.cross(n, q) - gamma * sign_a * e1
    return mi.Vector3f(m - q)


def tangent_warp(x, c, t: TangentSources, surface) -> mi.Point3f:
    r""":math:`W(X) = \mathrm{proj}(X + w(d(X, C))(T(X) - X))`; X itself where it does not move."""
    w = weight_dr(t.kernel, _distance(x, c, t.distance, surface), t.radius)
    step = mi.Vector3f(w * tangent_move(x, c, t))
    return dr.select(dr.any(step != 0), surface.project_dr(x + step, x), x)


def _is_drag(buf, k) -> mi.Bool:
    return gather(buf, k, "warp") == WARPS.index("drag")


def _in_reach(x, b, reach2) -> mi.Bool:
    """Where the drag's kernel may be non-zero: one comparison against the packed reach.

    Points that pass but lie outside get w = 0 from :func:`warp`, so results are bit for bit
    those without the branch.
    """
    return dr.squared_norm(x - b) < reach2


def lookup_sequential(x, buf, count, surface):
    r""":math:`L = W_1 \circ \dots \circ W_n`: apply the newest edit first."""

    def body(k, p):
        k = k - 1
        b, reach2 = gather(buf, k, "target"), gather(buf, k, "reach2")

        def moved(p, b):
            return dr.if_stmt(
                args=(p, b), cond=_is_drag(buf, k),
                true_fn=lambda p, b: warp(p, b, DragSources.gather(buf, k), surface),
                false_fn=lambda p, b: tangent_warp(p, b, TangentSources.gather(buf, k), surface),
                label="shadeedit_kind")

        p = dr.if_stmt(args=(p, b), cond=_in_reach(p, b, reach2), true_fn=moved,
                       false_fn=lambda p, b: mi.Point3f(p), label="shadeedit_warp")
        return k, p

    _, p = dr.while_loop(state=(mi.UInt32(count), mi.Point3f(x)), cond=lambda k, p: k > 0,
                         body=body, labels=("k", "p"), label="shadeedit_sequential")
    return p


def lookup_paper(x, buf, count, surface):
    r"""Equation (1) literally: :math:`L(X) = \mathrm{proj}(X + \sum_k w_k(X) D_k)`."""

    def body(k, s):
        b, reach2 = gather(buf, k, "target"), gather(buf, k, "reach2")

        def drag_move(s, b):
            g = DragSources.gather(buf, k)
            w = weight_dr(g.kernel, _distance(x, b, g.distance, surface), g.radius)
            return mi.Vector3f(s + w * (g.source - b))

        def operator_move(s, b):
            t = TangentSources.gather(buf, k)
            w = weight_dr(t.kernel, _distance(x, b, t.distance, surface), t.radius)
            return mi.Vector3f(s + w * tangent_move(x, b, t))

        def moved(s, b):
            return dr.if_stmt(args=(s, b), cond=_is_drag(buf, k), true_fn=drag_move,
                              false_fn=operator_move, label="shadeedit_kind")

        s = dr.if_stmt(args=(s, b), cond=_in_reach(x, b, reach2), true_fn=moved,
                       false_fn=lambda s, b: mi.Vector3f(s), label="shadeedit_move")
        return k + 1, s

    _, s = dr.while_loop(state=(mi.UInt32(0), mi.Vector3f(0)), cond=lambda k, s: k < count,
                         body=body, labels=("k", "s"), label="shadeedit_paper")
    return dr.select(dr.any(s != 0), surface.project_dr(x + s, x), x)


def lookup_dr(drags, mode: str, x, surface) -> mi.Point3f:
    """L(X) for Dr.Jit points on an analytic surface (with ``project_dr``).

    The drag count is opaque: neither moving nor adding a drag compiles anything.
    """
    if not drags:
        return mi.Point3f(x)
    count = dr.opaque(mi.UInt32, len(drags))
    fn = lookup_sequential if mode == "sequential" else lookup_paper
    return fn(x, pack(drags, surface), count, surface)


class AnalyticLookup:
    """The per-shading-point lookup of one analytic shape, for the ``shadeedit`` BSDF.

    The BSDF calls :meth:`lookup` for every shading point; it answers, for the points on its
    shape, the looked-up normal and position in world space.
    """

    def __init__(self, shape, surface, to_world: np.ndarray):
        self.shape_ptr = mi.ShapePtr(shape)
        self.surface = surface
        m = np.asarray(to_world, np.float64)
        self.to_world = mi.Matrix4f(m.astype(np.float32))
        self.to_object = mi.Matrix4f(np.linalg.inv(m).astype(np.float32))
        self.normal_to_world = mi.Matrix3f(np.linalg.inv(m[:3, :3]).T.astype(np.float32))
        for name in ("to_world", "to_object", "normal_to_world"):
            dr.make_opaque(getattr(self, name))
        self.set_edits((), "sequential")

    def set_edits(self, drags, mode: str) -> None:
        self.drags, self.mode = tuple(drags), mode
        if self.drags:
            self._packed = pack(self.drags, self.surface)
            self._count = dr.opaque(mi.UInt32, len(self.drags))

    def lookup(self, si, active):
        """(on this shape, world normal at L(X), world L(X)) for the interactions ``si``."""
        on = active & (si.shape == self.shape_ptr)
        x = _transform_point(self.to_object, si.p)
        if self.drags:
            fn = lookup_sequential if self.mode == "sequential" else lookup_paper
            x = fn(x, self._packed, self._count, self.surface)
        n = dr.normalize(self.normal_to_world @ self.surface.normal_dr(x))
        return on, n, _transform_point(self.to_world, x)


def _transform_point(m: mi.Matrix4f, p) -> mi.Point3f:
    h = m @ mi.Vector4f(p.x, p.y, p.z, 1)
    return mi.Point3f(h.x, h.y, h.z) / h.w
