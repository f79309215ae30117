r"""Highlight operators (Anjyo & Hiramitsu 2003; Anjyo et al. 2006) as lookup warps.

Each operator is a backward lookup about a centre C on the surface, with a kernel and a radius
like a drag's, in the chart of the surface around C (:mod:`.base`): with
:math:`q = (a, b)` a point's chart coordinates along the chart's axes :math:`e_1, e_2`
(C at the origin, :math:`e_2 = n \times e_1` turned counter-clockwise about the outward normal),

.. math:: W(X) = c^{-1}\big(q + w(d(X, C))\,(M(q) - q)\big)

with X itself wherever the move is zero, so that beyond a ``wendland`` radius nothing changes
bit for bit. M is the operator's *full* lookup in the tangent plane at C. On a mesh the chart
is the surface's own (distances and directions along it), so every point moves along the
surface; on the paper's sphere it is the tangent frame at C in space, ``(a, b, h)`` with the
height h above the tangent plane kept, and :math:`c^{-1}` the radial projection: the old
:math:`W(X) = \mathrm{proj}(X + w\,(T(X) - X))`. Operators with a ``direction`` d take
:math:`e_1` along d projected into the tangent plane.

A lookup is *backward*: X shows what the unedited surface shows at M(q). To make the highlight
*grow* by s, X looks up :math:`q / s`. Operators compose with drags in the same stack, in the
order they were made (sequential and paper modes: :mod:`.evaluate`), and are evaluated per
shading point on analytic shapes too (:mod:`.analytic`, from :meth:`Operator.coefficients`).

Fold bounds (``wendland``, the chart distance): scale never folds for s >= 1 and not for
s > 0.31; rotate folds from about |θ| = 130°; split keeps each side's orientation while
δ/2 < r / 2.109 (it jumps at its dividing line by design); square never folds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ShadeEditError, checked_calls
from ..geometry import Surface
from ..values import choice, number, point3
from .base import DISTANCES, MAX_RADIUS, Edit, register
from .weights import KERNELS

#: The largest scale factor, and its inverse the smallest (1/s stays finite in float32).
MAX_FACTOR = 1e6


@dataclass(frozen=True)
class TangentFrame:
    """The tangent plane at an operator's centre in space: C, the normal n and (if any) e1, e2.

    Used where the lookup runs per shading point on an analytic sphere (:mod:`.analytic`).
    """

    c: np.ndarray
    n: np.ndarray
    e1: np.ndarray | None = None
    e2: np.ndarray | None = None


class Operator(Edit):
    """What the four operators share: a centre C, a radius, a kernel, a distance, and the
    step ``M(q) - q`` from the operator's tangent map M.

    Subclasses are frozen dataclasses whose first field is ``center`` and that define
    :meth:`tangent_map`, :meth:`max_step` and :meth:`coefficients`.
    """

    #: Whether the operator needs a ``direction`` for its tangent axes.
    needs_axes = False

    def __post_init__(self):
        what = self.type
        set_ = object.__setattr__  # frozen
        set_(self, "center", point3(self.center, f"{what} center"))
        set_(self, "radius", float(number(self.radius, f"{what} radius", lo=0, lo_open=True,
                                          hi=MAX_RADIUS)))
        set_(self, "kernel", choice(self.kernel, "kernel", KERNELS))
        if self.distance is not None:
            set_(self, "distance", choice(self.distance, "distance", DISTANCES))
        if self.needs_axes:
            d = point3(self.direction, f"{what} direction")
            if not any(d):
                raise ShadeEditError(f"{what} direction must not be zero, got {list(d)}")
            set_(self, "direction", d)
        self._check()

    def _check(self) -> None:
        """Check and normalise the operator's own parameters."""

    # ------------------------------------------------------------ maths
    @property
    def origin(self):
        """C: the operator works in the chart around its centre."""
        return self.center

    @property
    def axis(self):
        """The chart's first axis: ``direction`` (projected into the tangent plane)."""
        return self.direction if self.needs_axes else None

    def tangent_map(self, q: np.ndarray) -> np.ndarray:
        """M(q): the tangent point ``(N, 2)`` that the tangent point ``q`` ``(N, 2)`` (its
        coordinates ``(a, b)`` along e1, e2) looks up."""
        raise NotImplementedError

    def max_step(self) -> float:
        """An upper bound of ``|M(q) - q|`` for ``|q| <`` radius."""
        raise NotImplementedError

    def step(self, coords: np.ndarray, center: np.ndarray) -> np.ndarray:
        r""":math:`M(q) - q` with :math:`q` the first two chart coordinates (C's subtracted);
        the others (a height above the tangent plane) are kept."""
        coords = np.asarray(coords, np.float64)
        q = coords[:, :2] - np.asarray(center, np.float64)[:2]
        out = np.zeros_like(coords)
        out[:, :2] = self.tangent_map(q) - q
        return out

    def reach(self, center: np.ndarray) -> float:
        return float(np.linalg.norm(np.asarray(center)[:2])) + self.radius + self.max_step()

    def step_bound(self, center: np.ndarray) -> float:
        return self.max_step()

    def coefficients(self) -> tuple[float, float, float, float]:
        r"""(alpha, beta, gamma, sigma) with which every operator's M is one formula:

        .. math:: M(q) = \big(\alpha + \sigma (\lVert q\rVert_\infty / \lVert q\rVert_2 - 1)\big)
                  \,q + \beta\,(n \times q) - \gamma\,\mathrm{sgn}(e_1 \cdot q)\,e_1

        (:mod:`.analytic` evaluates this form per shading point).
        """
        raise NotImplementedError

    def frame(self, surface: Surface) -> TangentFrame:
        """The tangent plane at C: n from ``surface.normal(surface.project(C))``, and e1, e2.

        Raises
        ------
        ShadeEditError
            If the surface has no normal there, or ``direction`` is along the normal.
        """
        c = np.asarray(self.center, np.float64)
        n = surface.normal(surface.project(c[None]))[0]
        if not np.isfinite(n).all():
            raise ShadeEditError(
                f"{self.type} center {c.round(4).tolist()} has no surface normal on {surface!r}")
        if not self.needs_axes:
            return TangentFrame(c, n)
        d = np.asarray(self.direction, np.float64)
        t = d - (d @ n) * n
        length = np.linalg.norm(t)
        if not length > 1e-6 * np.linalg.norm(d):
            raise ShadeEditError(
                f"{self.type} direction {d.round(4).tolist()} is along the surface normal at"
                " the center; give a direction in the tangent plane")
        e1 = t / length
        return TangentFrame(c, n, e1, np.cross(n, e1))

    # ------------------------------------------------------------ surface
    def points(self):
        return [self.center]

    def point_names(self):
        return [f"{self.type} center"]

    def with_points(self, points) -> Operator:
        (c,) = points
        return self.replace(center=tuple(float(v) for v in c))

    def check_on(self, surface: Surface) -> None:
        """A ``direction`` along the normal at C fails here, not at render time."""
        self.frame(surface)

    def replace(self, **changes) -> Operator:
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)

    def analytic_fields(self, surface: Surface) -> dict:
        frame = self.frame(surface)
        return {"warp": "tangent", "normal": frame.n,
                "axis": frame.e1 if frame.e1 is not None else (0.0, 0.0, 0.0),
                "coefficients": self.coefficients()}

    # ------------------------------------------------------------ files
    def to_dict(self) -> dict:
        d = {"type": self.type}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "distance" and value is None:
                continue
            d[f.name] = list(value) if isinstance(value, tuple) else value
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Operator:
        fields = dataclasses.fields(cls)
        names = {f.name for f in fields}
        unknown = set(d) - names - {"type", "shape"}
        if unknown:
            raise ShadeEditError(
                f"unknown {cls.type} field(s): {', '.join(sorted(map(str, unknown)))}")
        for f in fields:
            required = (f.default is dataclasses.MISSING
                        and f.default_factory is dataclasses.MISSING)
            if required and f.name not in d:
                raise ShadeEditError(f"{cls.type} is missing {f.name!r}")
        return cls(**{k: v for k, v in d.items() if k in names})


@checked_calls
@dataclass(frozen=True)
class Scale(Operator):
    r"""Grow (``factor`` s > 1) or shrink (s < 1) the shading about the centre C.

    .. math:: T(X) = C + h\,n + q / s, \qquad M(q) = q / s

    X looks up the point 1/s as far from C in the tangent plane, so that what was at
    distance ρ from C appears at distance s ρ: the highlight grows by s (its area by s²)
    where w = 1. With the ``wendland`` kernel the warp never folds for s >= 1, and not for
    s > 0.31 (the tangent-plane map ρ ↦ ρ (1 - w(ρ)(1 - 1/s)) stays increasing).

    Parameters
    ----------
    center
        C, an object-space point on the surface.
    factor
        s, between 1e-6 and 1e6.
    radius, kernel, distance
        The kernel w(d(X, C)), as a drag's (``wendland`` or ``inverse``; Euclidean or
        geodesic d).
    """

    center: tuple[float, float, float]
    factor: float
    radius: float
    kernel: str = "wendland"
    distance: str | None = None

    type = "scale"

    def _check(self):
        s = number(self.factor, "scale factor", lo=1 / MAX_FACTOR, hi=MAX_FACTOR)
        object.__setattr__(self, "factor", float(s))

    def tangent_map(self, q):
        """M(q) = q / s."""
        return q / self.factor

    def max_step(self):
        return self.radius * abs(1 - 1 / self.factor)

    def coefficients(self):
        return (1.0 / self.factor, 0.0, 0.0, 0.0)


@checked_calls
@dataclass(frozen=True)
class Rotate(Operator):
    r"""Rotate the shading about the surface normal n at C by ``angle`` θ (degrees).

    θ > 0 turns the shading counter-clockwise seen from outside (looking along -n; the
    right-hand rule about n). Backward, X looks up the offset turned by -θ:

    .. math:: T(X) = C + h\,n + R_n(-\theta)\,q, \qquad
              M(q) = R_n(-\theta)\,q = \cos\theta\,q - \sin\theta\,(n \times q)

    (Rodrigues' formula for :math:`q \perp n`). Where 0 < w < 1 the lookup is the chord
    :math:`q + w (R_n(-\theta) q - q)`: the shading turns by less there (a rotated ellipse
    bends slightly), and with the ``wendland`` kernel the warp folds from about
    :math:`|\theta| = 130°` (turn twice instead). Choose the radius a few times the size of
    what should turn rigidly.

    Parameters
    ----------
    center
        C, an object-space point on the surface.
    angle
        θ in degrees, between -360 and 360.
    radius, kernel, distance
        The kernel w(d(X, C)), as a drag's.
    """

    center: tuple[float, float, float]
    angle: float
    radius: float
    kernel: str = "wendland"
    distance: str | None = None

    type = "rotate"

    def _check(self):
        a = number(self.angle, "rotate angle (degrees)", lo=-360, hi=360)
        object.__setattr__(self, "angle", float(a))

    def tangent_map(self, q):
        r"""M(q) = cos θ q - sin θ (n × q); n × (a, b) = (-b, a)."""
        theta = math.radians(self.angle)
        c, s = math.cos(theta), math.sin(theta)
        return np.stack([c * q[:, 0] + s * q[:, 1], c * q[:, 1] - s * q[:, 0]], 1)

    def max_step(self):
        return 2 * self.radius * abs(math.sin(math.radians(self.angle) / 2))

    def coefficients(self):
        theta = math.radians(self.angle)
        return (math.cos(theta), -math.sin(theta), 0.0, 0.0)


@checked_calls
@dataclass(frozen=True)
class Split(Operator):
    r"""Split the shading at C into two copies, ``separation`` δ apart along ``direction``.

    The line through C perpendicular to e1 (in the tangent plane) divides the points; each
    side looks up towards C by δ/2, so that the shading at C appears twice, at
    :math:`C \pm (\delta/2)\,e_1` (where w = 1):

    .. math:: T(X) = X - \tfrac{\delta}{2}\,\mathrm{sgn}(a)\,e_1, \qquad
              M(q) = q - \tfrac{\delta}{2}\,\mathrm{sgn}(e_1 \cdot q)\,e_1

    (sgn(0) = 0: the line itself does not move). As in Anjyo's split, the lookup jumps across
    the line; a highlight symmetric about it shows no seam, and a round highlight of
    radius ρ becomes two separate ones once δ > 2ρ. On a mesh, whose lookups are interpolated
    across each triangle, the triangles the line crosses blend the two looked-up points through
    C: a hairline of the shading at C, one triangle wide (none on an analytic sphere). Each
    side is a drag of length w δ/2 and keeps its orientation while δ/2 < r / 2.1
    (``wendland``).

    Parameters
    ----------
    center
        C, an object-space point on the surface.
    direction
        d: the axis the two copies lie along (projected onto the tangent plane at C, e1).
    separation
        δ > 0, the distance between the two copies (object units).
    radius, kernel, distance
        The kernel w(d(X, C)), as a drag's.
    """

    center: tuple[float, float, float]
    direction: tuple[float, float, float]
    separation: float
    radius: float
    kernel: str = "wendland"
    distance: str | None = None

    type = "split"
    needs_axes = True

    def _check(self):
        d = number(self.separation, "split separation", lo=0, lo_open=True, hi=MAX_RADIUS)
        object.__setattr__(self, "separation", float(d))

    def tangent_map(self, q):
        r"""M(q) = q - (δ/2) sgn(e1 · q) e1."""
        out = np.array(q, np.float64)
        out[:, 0] -= 0.5 * self.separation * np.sign(q[:, 0])
        return out

    def max_step(self):
        return 0.5 * self.separation

    def coefficients(self):
        return (1.0, 0.0, 0.5 * self.separation, 0.0)


@checked_calls
@dataclass(frozen=True)
class Square(Operator):
    r"""Squash the shading about C toward a square with axes e1, e2 (from ``direction``).

    A radial remapping by the ratio of the L-infinity to the L2 norm of the tangent offset
    (strength σ; σ = 1 the full square):

    .. math:: T(X) = C + h\,n + M(q), \qquad
              M(q) = \Big(1 + \sigma \big(\tfrac{\lVert q \rVert_\infty}{\lVert q \rVert_2}
              - 1\big)\Big)\,q, \qquad \lVert q \rVert_\infty = \max(|a|, |b|)

    (M(0) = 0). With σ = 1 the point at offset q looks up the point at distance
    :math:`\lVert q \rVert_\infty` along the same ray, so the square of half-side ρ shows the
    circle of radius ρ: a round highlight becomes the square around it (where w = 1). Rays
    keep their direction and the radial map stays increasing: it never folds.

    Parameters
    ----------
    center
        C, an object-space point on the surface.
    direction
        d: the first axis of the square (projected onto the tangent plane at C, e1).
    strength
        σ between 0 (no change) and 1 (default: a square).
    radius, kernel, distance
        The kernel w(d(X, C)), as a drag's.
    """

    center: tuple[float, float, float]
    direction: tuple[float, float, float]
    radius: float
    strength: float = 1.0
    kernel: str = "wendland"
    distance: str | None = None

    type = "square"
    needs_axes = True

    def _check(self):
        s = number(self.strength, "square strength", lo=0, hi=1)
        object.__setattr__(self, "strength", float(s))

    def tangent_map(self, q):
        r"""M(q) = (1 + σ (‖q‖∞ / ‖q‖₂ - 1)) q."""
        a, b = q[:, 0], q[:, 1]
        l2 = np.hypot(a, b)
        linf = np.maximum(np.abs(a), np.abs(b))
        ratio = np.divide(linf, l2, out=np.ones_like(l2), where=l2 > 0)
        return (1 + self.strength * (ratio - 1))[:, None] * q

    def max_step(self):
        return self.radius * self.strength * (1 - 1 / math.sqrt(2))

    def coefficients(self):
        return (1.0, 0.0, 0.0, self.strength)


#: The operator kinds by their ``type`` in edit files.
OPERATORS: dict[str, type[Operator]] = {k.type: k for k in (Scale, Rotate, Split, Square)}
for _kind in OPERATORS.values():
    register(_kind)
