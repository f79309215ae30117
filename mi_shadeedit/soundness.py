r"""Is the edit sound? Where a lookup field L folds over and where it stretches.

A drag moves what each point shows: X shows what was at L(X). Where L folds over (its
Jacobian restricted to the surface has a negative determinant) the shading there is a mirror
image of the shading elsewhere, with a crease at the fold; where it stretches a little of the
original shading covers a lot of the surface. For one Wendland drag on a plane,
L(X) = X + w(|X - B|) (A - B) folds where :math:`1 + w'(d) |A - B| < 0` along the drag; as
:math:`\max |w'| = 2.109 / r` (at d = r/4), it folds exactly when |A - B| > r / 2.109.

Per triangle :func:`report` measures the Jacobian J of L from the triangle (v0, v1, v2) to
its image (L(v0), L(v1), L(v2)): both are written in orthonormal bases of tangent planes (at
the rest triangle, the mean of its corners' rest normals; at the image, the mean of the
normals at the looked-up points), so that J is a 2x2 matrix,

.. math:: \det J = \frac{((L_1 - L_0) \times (L_2 - L_0)) \cdot \bar n_L}
                        {((v_1 - v_0) \times (v_2 - v_0)) \cdot \bar n},

negative where the image is wound the other way (folded); ``|det J|`` is the ratio of areas and
the larger singular value of J the stretch. The target plane is that of the surface at the
lookup (not the rest triangle's), so a lookup that carries a triangle far round a curved
object is not mistaken for a fold. An unmoved triangle has J = I exactly.

Usage::

    from mi_shadeedit.soundness import report

    r = report(session)                    # the default shape's current edit stack
    print(r.folded_fraction, r.max_stretch)
    image = r.image(session)               # (H, W, 3): folded red, stretch grey -> blue
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ShadeEditError

__all__ = ["Report", "report", "triangle_jacobians", "FOLDED_COLOR"]

#: Colour of folded triangles in :meth:`Report.image`.
FOLDED_COLOR = (0.95, 0.05, 0.05)
#: Colours of the stretch ramp: unstretched, and at ``max_stretch`` or more.
RAMP = ((0.82, 0.82, 0.82), (0.10, 0.35, 0.95))


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def _basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents (t1, t2) with t1 x t2 = n, per row (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t1 = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], 1)
    t2 = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], 1)
    return t1, t2


def _in_plane(e1, e2, n) -> np.ndarray:
    """``(F, 2, 2)``: the edges e1, e2 (columns) in a tangent basis of the plane normal to n."""
    t1, t2 = _basis(n)
    return np.stack([np.stack([np.einsum("ij,ij->i", e, t) for e in (e1, e2)], 1)
                     for t in (t1, t2)], 1)


def triangle_jacobians(rest: np.ndarray, rest_normals: np.ndarray, looked: np.ndarray,
                       looked_normals: np.ndarray, faces: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per triangle: det J, and the larger and smaller singular values of J.

    Parameters
    ----------
    rest, rest_normals
        ``(V, 3)`` vertex positions X and unit normals there.
    looked, looked_normals
        ``(V, 3)`` lookup points L(X) and unit surface normals at them.
    faces
        ``(F, 3)`` triangles.

    Returns
    -------
    det, stretch, squash
        ``(F,)`` each. Degenerate rest triangles (no area in their tangent plane) get J = I.
    """
    f = np.asarray(faces, np.int64)
    n_rest = _unit(rest_normals[f].sum(axis=1))
    n_look = _unit(looked_normals[f].sum(axis=1))
    p = _in_plane(rest[f[:, 1]] - rest[f[:, 0]], rest[f[:, 2]] - rest[f[:, 0]], n_rest)
    q = _in_plane(looked[f[:, 1]] - looked[f[:, 0]], looked[f[:, 2]] - looked[f[:, 0]], n_look)
    det_p = p[:, 0, 0] * p[:, 1, 1] - p[:, 0, 1] * p[:, 1, 0]
    scale = np.einsum("ijk,ijk->i", p, p)
    ok = np.abs(det_p) > 1e-12 * np.maximum(scale, 1e-300)
    jac = np.tile(np.eye(2), (len(f), 1, 1))
    inv = np.stack([np.stack([p[ok, 1, 1], -p[ok, 0, 1]], 1),
                    np.stack([-p[ok, 1, 0], p[ok, 0, 0]], 1)], 1) / det_p[ok, None, None]
    jac[ok] = q[ok] @ inv
    same = np.all(looked[f] == rest[f], axis=(1, 2))  # unmoved: exactly the identity
    jac[same] = np.eye(2)
    det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
    frob = np.einsum("ijk,ijk->i", jac, jac)
    root = np.sqrt(np.maximum(frob * frob - 4 * det * det, 0.0))
    stretch = np.sqrt((frob + root) / 2)
    squash = np.sqrt(np.maximum(frob - root, 0.0) / 2)
    return det, stretch, squash


@dataclass
class Report:
    """The soundness of one shape's lookup field.

    Attributes
    ----------
    shape
        The shape's id.
    faces
        ``(F, 3)`` its triangles.
    det
        ``(F,)`` det J per triangle: the signed ratio of looked-up to rest area.
    stretch, squash
        ``(F,)`` the larger and smaller singular values of J (1 where unedited).
    areas
        ``(F,)`` rest areas (object space).
    vertex_stretch
        ``(V,)`` the largest stretch of the triangles at each vertex (an overlay value).
    vertex_folded
        ``(V,)`` whether a triangle at the vertex is folded.
    """

    shape: str
    faces: np.ndarray
    det: np.ndarray
    stretch: np.ndarray
    squash: np.ndarray
    areas: np.ndarray
    vertex_stretch: np.ndarray = field(repr=False)
    vertex_folded: np.ndarray = field(repr=False)

    @property
    def folded(self) -> np.ndarray:
        """``(F,)`` bool: triangles whose image is wound the other way (det J < 0)."""
        return self.det < 0

    @property
    def folded_fraction(self) -> float:
        """Share of the surface's area that is folded over (0 for a sound edit)."""
        total = float(self.areas.sum())
        return float(self.areas[self.folded].sum()) / total if total > 0 else 0.0

    @property
    def folded_triangles(self) -> int:
        return int(self.folded.sum())

    @property
    def max_stretch(self) -> float:
        """The largest singular value of J over the mesh (1: nothing stretched)."""
        return float(self.stretch.max()) if len(self.stretch) else 1.0

    @property
    def min_squash(self) -> float:
        """The smallest singular value of J over the mesh (1: nothing compressed)."""
        return float(self.squash.min()) if len(self.squash) else 1.0

    @property
    def area_ratio_range(self) -> tuple[float, float]:
        """Smallest and largest |det J|: how much area the edit takes away or adds."""
        a = np.abs(self.det)
        return (float(a.min()), float(a.max())) if len(a) else (1.0, 1.0)

    def summary(self) -> str:
        lo, hi = self.area_ratio_range
        return (f"{self.shape}: {self.folded_triangles} folded triangles"
                f" ({100 * self.folded_fraction:.3g}% of the area), max stretch"
                f" {self.max_stretch:.3g}, area ratio {lo:.3g}..{hi:.3g}")

    def colors(self, max_stretch: float = 3.0) -> np.ndarray:
        """``(F, 3)`` per-triangle colours: folded red, stretch on a grey-to-blue ramp.

        The ramp is logarithmic: 1 (unstretched) grey, ``max_stretch`` and above blue.
        """
        if not max_stretch > 1:
            raise ShadeEditError(f"max_stretch must be > 1, got {max_stretch!r}")
        t = np.clip(np.log(np.maximum(self.stretch, 1.0)) / np.log(max_stretch), 0, 1)
        lo, hi = (np.asarray(c) for c in RAMP)
        rgb = lo + t[:, None] * (hi - lo)
        rgb[self.folded] = FOLDED_COLOR
        return rgb

    def image(self, session, sensor=None, resolution=None, max_stretch: float = 3.0,
              background: float = 0.03, supersample: int = 2) -> np.ndarray:
        """A picture of the report: the object seen by the session's camera, coloured.

        Camera rays are traced through the session's scene (which is not changed); each hit on
        this shape takes its triangle's colour (:meth:`colors`), shaded by the cosine between
        the view and the shape's own normal; other shapes are dim grey.

        Parameters
        ----------
        session
            The session the report was made from.
        sensor, resolution
            The camera (default: the scene's, at ``resolution``).
        max_stretch
            The stretch shown fully blue.
        background
            Grey level where no ray hits.
        supersample
            Rays per pixel along each axis (anti-aliasing).

        Returns
        -------
        numpy.ndarray
            ``(H, W, 3)`` float32, linear, in [0, 1].
        """
        import mitsuba as mi

        editable = session.editable(self.shape)
        sensor = sensor or session.camera(resolution)
        w, h = (int(v) for v in sensor.film().crop_size())
        k = int(supersample)
        if k < 1:
            raise ShadeEditError(f"supersample must be >= 1, got {supersample!r}")
        ys, xs = np.meshgrid((np.arange(h * k) + 0.5) / (h * k),
                             (np.arange(w * k) + 0.5) / (w * k), indexing="ij")
        position = mi.Point2f(xs.ravel().astype(np.float32), ys.ravel().astype(np.float32))
        ray, _ = sensor.sample_ray(0.0, 0.5, position, mi.Point2f(0.5, 0.5))
        si = session.scene.ray_intersect(ray)
        valid = np.array(si.is_valid(), bool)
        mine = np.array(si.shape == mi.ShapePtr(editable.shape), bool) & valid
        prim = np.array(si.prim_index, np.int64)
        n = np.array(si.sh_frame.n, np.float64).reshape(3, -1).T
        d = np.array(ray.d, np.float64).reshape(3, -1).T
        shade = 0.25 + 0.75 * np.abs(np.einsum("ij,ij->i", n, d))
        rgb = np.full((len(valid), 3), float(background))
        rgb[valid] = 0.3 * shade[valid, None]
        colors = self.colors(max_stretch)
        rgb[mine] = colors[np.clip(prim[mine], 0, len(colors) - 1)] * shade[mine, None]
        image = rgb.reshape(h, k, w, k, 3).mean(axis=(1, 3))
        return np.clip(image, 0, 1).astype(np.float32)


def chart_folds(field, drags, faces: np.ndarray) -> np.ndarray:
    """``(F,)`` bool: triangles that some edit of a sequential stack turns over in its chart.

    L = W_1 o ... o W_n: the vertices go through W_n first, then the others; a triangle is
    folded where any W_k maps it to a triangle of the opposite winding in W_k's chart (its
    corners both before and after that step in the chart; triangles W_k does not move, or
    that leave its chart, are not judged by it).
    """
    from .edits.evaluate import place, warp

    surface = field.surface
    points = field.rest
    folded = np.zeros(len(faces), bool)

    def area(c):
        return ((c[:, 1, 0] - c[:, 0, 0]) * (c[:, 2, 1] - c[:, 0, 1])
                - (c[:, 1, 1] - c[:, 0, 1]) * (c[:, 2, 0] - c[:, 0, 0]))

    for edit in reversed(list(drags)):
        chart = place(edit, surface).chart
        moved = warp(edit, points, surface)
        changed = np.any(moved.p != points.p, axis=1)
        touched = np.flatnonzero(changed[faces].any(axis=1))
        if len(touched):
            corners = faces[touched].ravel()
            before = chart.coords(points.take(corners)).reshape(-1, 3, 2)
            after = chart.coords(moved.take(corners)).reshape(-1, 3, 2)
            ok = np.isfinite(before).all(axis=(1, 2)) & np.isfinite(after).all(axis=(1, 2))
            a0, a1 = area(before[ok]), area(after[ok])
            folded[touched[ok]] |= (a0 * a1) < 0
        points = moved
    return folded


def report(session, shape: str | None = None, drags=None, mode: str | None = None) -> Report:
    """The fold-over and stretch report of a mesh's lookup field.

    Parameters
    ----------
    session
        A :class:`~mi_shadeedit.session.Session`.
    shape
        The editable mesh's id (default: the session's default shape).
    drags
        The edit stack to judge (default: the shape's current one); e.g. a drag being made.
    mode
        Its edit mode (default: the stack's).
    """
    from .editable import EditableMesh

    editable = session.editable(shape)
    if not isinstance(editable, EditableMesh):
        raise ShadeEditError(f"shape {editable.id!r} has no vertices (an analytic shape):"
                             " the report needs a mesh")
    drags = list(editable.edits.drags if drags is None else drags)
    mode = mode or editable.edits.mode
    fld = editable.field
    looked, looked_normals = fld.evaluate(drags, mode)
    rest = fld.rest.p
    rest_normals = fld.evaluate([], mode)[1]
    faces = editable.faces
    det, stretch, squash = triangle_jacobians(rest, rest_normals, looked, looked_normals, faces)
    if hasattr(fld.surface, "topology") and mode == "sequential":
        # On a mesh each edit moves points in its chart: folds are told there, edit by edit
        # (the 3D measure is blind where a lookup straddles a crease).
        flipped = chart_folds(fld, drags, faces)
        det = np.where(flipped, -np.abs(det), np.abs(det))
    e1 = rest[faces[:, 1]] - rest[faces[:, 0]]
    e2 = rest[faces[:, 2]] - rest[faces[:, 0]]
    areas = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    v_stretch = np.ones(len(rest))
    np.maximum.at(v_stretch, faces.ravel(), np.repeat(stretch, 3))
    v_folded = np.zeros(len(rest), bool)
    v_folded[faces[det < 0].ravel()] = True
    return Report(editable.id, faces, det, stretch, squash, areas, v_stretch, v_folded)
