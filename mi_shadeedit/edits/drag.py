r"""The drag edit (DESIGN §2): the surface at B shows what the unedited surface showed at A.

A drag works in the chart around its source A (:mod:`.base`), where it is the paper's
equations (1) and (2) in the plane,

.. math:: W(X) = c^{-1}\big(c(X) + w(d(X, B))\,(c(A) - c(B))\big),
          \qquad c(A) = 0           \qquad (1, 2)

so that B is carried exactly to A, and every point moves along the surface. On the paper's
sphere the chart is the ambient space and :math:`c^{-1}` the radial projection, which is the
paper's :math:`W(X) = \mathrm{proj}(X + w\,(A - B))` exactly.

``d`` is the kernel's distance: along the surface in the chart (``surface``, the default on
meshes), straight (``euclidean``, the paper's, the default on spheres) or the heat method's
geodesic (``geodesic``). With ``wendland`` and the chart distance the warp of a drag cannot
fold while the drag is shorter than r / 2.109 along the surface (:mod:`.weights`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ShadeEditError, checked_calls
from ..values import choice, number, point3
from .base import DISTANCES, MAX_RADIUS, Edit, register
from .weights import KERNELS

#: Default radius, as a multiple of the drag length.
DEFAULT_RADIUS_FACTOR = 3.0


@register
@checked_calls
@dataclass(frozen=True)
class Drag(Edit):
    """One drag edit: the surface at ``target`` (B) shows what ``source`` (A) showed.

    Parameters
    ----------
    source, target
        Object-space points on the surface.
    kernel
        ``"wendland"`` (default, compact support) or ``"inverse"`` (the paper's, clamped).
    radius
        Kernel radius in object units; default ``3 |A - B|`` (a Session makes it three
        times the drag's length along the surface on meshes).
    distance
        ``"surface"``, ``"euclidean"`` or ``"geodesic"``; None (default): the surface's
        own default (``surface`` on meshes, ``euclidean`` on spheres).
    """

    source: tuple[float, float, float]
    target: tuple[float, float, float]
    kernel: str = "wendland"
    radius: float | None = None
    distance: str | None = None

    #: Name of this edit kind in edit files.
    type = "drag"

    def __post_init__(self):
        a = point3(self.source, "drag source")
        b = point3(self.target, "drag target")
        object.__setattr__(self, "source", a)
        object.__setattr__(self, "target", b)
        object.__setattr__(self, "kernel", choice(self.kernel, "kernel", KERNELS))
        if self.distance is not None:
            object.__setattr__(self, "distance", choice(self.distance, "distance", DISTANCES))
        radius = self.radius
        if radius is None:
            radius = DEFAULT_RADIUS_FACTOR * math.dist(a, b) or 1e-6
        radius = number(radius, "drag radius", lo=0, lo_open=True, hi=MAX_RADIUS)
        object.__setattr__(self, "radius", float(radius))

    @property
    def move(self) -> np.ndarray:
        """D = A - B, the move vector of equation (1) under backward lookup (in space)."""
        return np.subtract(self.source, self.target)

    # ------------------------------------------------------------ Edit
    @property
    def origin(self) -> tuple[float, float, float]:
        """A: the drag works in the chart around its source."""
        return self.source

    @property
    def center(self) -> tuple[float, float, float]:
        """T = B: the kernel is centred on the target (equation 2)."""
        return self.target

    def step(self, coords: np.ndarray, center: np.ndarray) -> np.ndarray:
        """c(A) - c(B) = -c(B) at every point: the term of equation (1), in the chart."""
        if self.source == self.target:  # exactly nothing, not a rounding of B's chart point
            return np.zeros_like(coords)
        return np.broadcast_to(-np.asarray(center, np.float64), coords.shape)

    def reach(self, center: np.ndarray) -> float:
        """B's chart distance from A plus the radius: every point the kernel reaches and
        every point it looks up lies that close to A in the chart."""
        return float(np.linalg.norm(center)) + self.radius

    def step_bound(self, center: np.ndarray) -> float:
        return float(np.linalg.norm(center))

    def points(self):
        return [self.source, self.target]

    def point_names(self):
        return ["drag source", "drag target"]

    def with_points(self, points) -> Drag:
        a, b = points
        return Drag(tuple(a), tuple(b), self.kernel, self.radius, self.distance)

    # ------------------------------------------------------------- files
    FIELDS = ("type", "source", "target", "kernel", "radius", "distance")

    def to_dict(self) -> dict:
        d = {
            "type": self.type,
            "source": list(self.source),
            "target": list(self.target),
            "kernel": self.kernel,
            "radius": self.radius,
        }
        if self.distance is not None:
            d["distance"] = self.distance
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Drag:
        unknown = set(d) - set(cls.FIELDS) - {"shape"}
        if unknown:
            raise ShadeEditError(f"unknown drag field(s): {', '.join(sorted(map(str, unknown)))}")
        for key in ("source", "target"):
            if key not in d:
                raise ShadeEditError(f"drag is missing {key!r}")
        return cls(d["source"], d["target"], d.get("kernel", "wendland"), d.get("radius"),
                   d.get("distance"))

    # ------------------------------------------------------- analytic shapes
    def analytic_fields(self, surface) -> dict:
        return {"warp": "drag", "source": self.source}
