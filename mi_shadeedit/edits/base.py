r"""What every edit kind provides, the registry of kinds, and snapping edits onto a surface.

Every edit is a lookup warp built on a chart of the surface around the edit's *origin* O
(:meth:`~mi_shadeedit.geometry.Surface.chart`): with :math:`c(X)` the chart coordinates of X,

.. math:: W(X) = c^{-1}\big(c(X) + w(d(X, C))\ \mathrm{step}(c(X))\big)

with X itself wherever the weight w is zero. C is the kernel's centre, w the kernel of
:mod:`.weights` and d the distance the edit names. An edit kind says where its chart sits
(``origin``, ``axis``), what ``step`` it makes at each chart point, and how far its chart must
reach (``reach``); :mod:`.evaluate` composes any of them, and nothing else needs to know the
kinds. A new kind is one module that subclasses :class:`Edit` and calls :func:`register`.

This module imports no edit kind: kinds import it.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShadeEditError
from ..geometry import Surface

#: Source and target may lie at most this fraction of the surface size off the surface.
SURFACE_TOLERANCE = 0.05
#: How an edit measures the distance d(X, C) of its kernel (None: the surface's default,
#: ``Surface.default_distance``).
DISTANCES = ("surface", "euclidean", "geodesic")
#: The largest radius accepted (object units): anything larger is a typo.
MAX_RADIUS = 1e30

#: Edit kinds by their ``type`` in edit files.
EDIT_KINDS: dict[str, type] = {}


def register(kind: type) -> type:
    """Register an edit kind under its ``type`` (a class decorator, above ``@dataclass``).

    Its hash is computed once per edit and kept: a stack is looked up by the tuple of its
    edits, hundreds of them late in a session, many times a move.
    """
    EDIT_KINDS[kind.type] = kind
    fields_hash = kind.__hash__

    def __hash__(self) -> int:
        held = self.__dict__.get("_hash")
        if held is None:
            held = fields_hash(self)
            object.__setattr__(self, "_hash", held)  # frozen: set past its __setattr__
        return held

    kind.__hash__ = __hash__
    return kind


class Edit:
    """The interface of every edit kind (frozen dataclasses; see the module notes).

    Attributes every kind has: ``radius``, ``kernel`` (:data:`~.weights.KERNELS`) and
    ``distance`` (:data:`DISTANCES`, or None for the surface's default).
    """

    type: str = "edit"

    def __getstate__(self) -> dict:
        # Not the kept hash: a string's hash differs from one process to the next.
        return {k: v for k, v in self.__dict__.items() if k != "_hash"}

    #: C: the centre of the kernel w(d(X, C)) (a field of operators, B of a drag).
    center: tuple[float, float, float]
    radius: float
    kernel: str
    distance: str | None

    # ------------------------------------------------------------ geometry
    @property
    def origin(self) -> tuple[float, float, float]:
        """O: where the edit's chart is centred (object space)."""
        raise NotImplementedError

    @property
    def axis(self) -> tuple[float, float, float] | None:
        """The direction of the chart's first axis at O (None: any)."""
        return None

    def step(self, coords: np.ndarray, center: np.ndarray) -> np.ndarray:
        """The move ``(N, dim)`` at chart points ``coords`` ``(N, dim)`` where w = 1.

        ``center`` is C's chart point. Chart coordinates beyond the first two (the height
        of an ambient chart, :class:`~mi_shadeedit.geometry.surface.SphereChart`) are
        carried by drags and kept by tangent-plane operators.
        """
        raise NotImplementedError

    def reach(self, center: np.ndarray) -> float:
        """How far from O in the chart the edit reaches or looks up, measuring the kernel
        along the surface (``center``: C's chart point)."""
        raise NotImplementedError

    def step_bound(self, center: np.ndarray) -> float:
        """An upper bound of ``|step|`` (``center``: C's chart point)."""
        raise NotImplementedError

    # ------------------------------------------------------------ points
    def points(self) -> list[tuple[float, float, float]]:
        """The object-space surface points that define the edit (snapped together)."""
        raise NotImplementedError

    def with_points(self, points) -> Edit:
        """The same edit with :meth:`points` replaced (checked again)."""
        raise NotImplementedError

    def point_names(self) -> list[str]:
        """What each of :meth:`points` is, for messages."""
        raise NotImplementedError

    def check_on(self, surface: Surface) -> None:
        """Refuse, with a one-line error, what this kind cannot be on ``surface``."""

    def on(self, surface: Surface) -> Edit:
        """This edit with its points snapped onto ``surface`` (see :func:`snap_edits`)."""
        return snap_edits([self], surface, numbered=False)[0]

    # ------------------------------------------------------------ files
    def to_dict(self) -> dict:
        raise NotImplementedError

    @classmethod
    def from_dict(cls, d: dict) -> Edit:
        raise NotImplementedError

    # ------------------------------------------------------- analytic shapes
    def analytic_fields(self, surface: Surface) -> dict:
        """The fields of this edit in the per-shading-point buffer of :mod:`.analytic`."""
        raise ShadeEditError(f"{self.type} edits have no per-shading-point form")


def edit_from_dict(d) -> Edit:
    """An edit record from its file form (dispatches on ``type``)."""
    if not isinstance(d, dict):
        raise ShadeEditError(f"each edit must be a JSON object, got {type(d).__name__}")
    kind = d.get("type")
    if not isinstance(kind, str) or kind not in EDIT_KINDS:
        raise ShadeEditError(
            f"unknown edit type {kind!r}; use one of {', '.join(EDIT_KINDS)}")
    return EDIT_KINDS[kind].from_dict(d)


def snap_points(points, surface: Surface, names) -> np.ndarray:
    """Object-space points snapped onto ``surface`` in one closest-point query.

    Points already on it (within 1e-6 of its size) stay exactly as given, so that
    save -> load is exact.

    Raises
    ------
    ShadeEditError
        Naming the first point (``names[i]``) with no nearest point, or farther than
        ``SURFACE_TOLERANCE * surface.size`` from the surface.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    nearest = surface.project(pts).p
    dist = np.linalg.norm(nearest - pts, axis=1)
    dist = np.where(np.isnan(dist), np.inf, dist)
    bad = np.flatnonzero(dist > SURFACE_TOLERANCE * surface.size)
    if len(bad):
        i = int(bad[0])
        where = [float(f"{v:.4g}") for v in pts[i]]
        if np.isinf(dist[i]):
            raise ShadeEditError(f"{names[i]} {where} has no nearest point on {surface!r}")
        raise ShadeEditError(
            f"{names[i]} {where} is {dist[i]:.3g} off the surface {surface!r}, more than"
            f" {SURFACE_TOLERANCE:.0%} of its size {surface.size:.3g}"
            " (edit points are object-space points on the surface)")
    return np.where((dist > 1e-6 * surface.size)[:, None], nearest, pts)


def snap_edits(edits, surface: Surface, numbers=None, numbered: bool = True) -> list[Edit]:
    """Every edit with its points snapped onto ``surface``, in one closest-point query.

    Errors name an edit "edit N", N from ``numbers`` (default: its position, from 1), unless
    ``numbered`` is false.
    """
    edits = list(edits)
    if not edits:
        return []
    numbers = list(numbers) if numbers is not None else list(range(1, len(edits) + 1))
    points, names, counts = [], [], []
    for n, e in zip(numbers, edits, strict=True):
        own = e.points()
        points += own
        names += [f"edit {n}: {name}" if numbered else name for name in e.point_names()]
        counts.append(len(own))
    snapped = snap_points(points, surface, names)
    out, at = [], 0
    for n, e, k in zip(numbers, edits, counts, strict=True):
        own = [tuple(float(v) for v in p) for p in snapped[at:at + k]]
        at += k
        moved = e if own == [tuple(p) for p in e.points()] else e.with_points(own)
        try:
            moved.check_on(surface)
        except ShadeEditError as err:
            raise ShadeEditError(f"edit {n}: {err}" if numbered else str(err)) from None
        out.append(moved)
    return out
