r"""L(X) on the host (numpy): composing edits, exactly at any surface points, and per vertex.

- ``sequential``: :math:`L = W_1 \circ W_2 \circ \dots \circ W_n` (W_n acts first), so the
  newest drag maps B to what the user saw at A.
- ``paper``: the literal sum of equation (1), :math:`L(X) = X + \sum_k w_k(X) D_k`, carried
  along the surface: each edit's move, weighed and computed at X, is made in turn in that
  edit's chart (on a plane exactly the sum; on the paper's sphere, whose chart is space, the
  moves are summed in space and projected once, as the paper writes it).

Every edit kind is a warp in a chart around its origin (:mod:`.base`); this module composes
any of them and knows no kind. An edit reaches only the points its kernel weighs, and only
those need the costly part, the walk along the surface.

The lookup as the renderer shows it, per vertex and per lattice, is :mod:`.field`'s.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..errors import ShadeEditError
from ..geometry import Surface, SurfacePoints
from .base import Edit
from .weights import reach as kernel_reach
from .weights import weight

MODES = ("sequential", "paper")

#: Charts are built a little beyond the reach they need, so that a drag in progress growing
#: its radius rebuilds its chart only a few times.
CHART_MARGIN = 1.5


#: The taper towards untrusted chart faces spans this many times the largest move made
#: near them: gentle enough never to fold (its slope, 1.5 / width, times the move stays 0.3).
TAPER_WIDTH = 5.0


@dataclass
class Placed:
    """An edit on a surface: its chart, C's chart point, the distance it measures, and the
    width of its taper towards where the chart cannot be trusted (0: none needed)."""

    edit: Edit
    chart: object
    center: np.ndarray
    distance: str
    taper: float = 0.0
    #: Per chart face, its corners' distances to the untrusted faces the kernel weighs.
    corner_away: np.ndarray | None = None

    def distances(self, points: SurfacePoints, coords: np.ndarray, surface: Surface):
        """d(X, C) at surface points with chart coordinates ``coords``."""
        if self.distance == "surface":
            return self.chart.surface_distance(coords, self.center)
        if self.distance == "geodesic":
            return surface.geodesic(np.asarray(self.edit.center), points)
        return np.linalg.norm(points.p - np.asarray(self.edit.center), axis=1)

    def weights(self, points: SurfacePoints, coords: np.ndarray, surface: Surface,
                taper: bool = True):
        r"""w(d(X, C)), tapered to zero towards where the chart cannot be trusted; zero
        outside the chart.

        The taper :math:`\tau = s(\min(1, a / \beta))`, :math:`s(t) = t^2 (3 - 2t)`, with a
        the distance along edges to the nearest untrusted face the kernel weighs (beyond a
        thin part of the surface, :func:`~mi_shadeedit.geometry.chart.build_chart`) and β
        :data:`TAPER_WIDTH` times the largest move the edit makes near such faces, but no
        more than their distance to C: the edit fades out before the surface folds away from
        its chart, so it never tears there; where it moves little there it changes almost
        nothing; and C (a drag's B) is never tapered.
        """
        w = np.zeros(len(points))
        ok = np.isfinite(coords).all(axis=1)
        if ok.any():
            sub = points.take(ok)
            w[ok] = weight(self.edit.kernel, self.distances(sub, coords[ok], surface),
                           self.edit.radius)
            if taper and self.taper > 0:
                a = self.chart.untrusted_distance(sub, self.corner_away, self.taper)
                t = np.minimum(a / self.taper, 1.0)
                w[ok] *= t * t * (3 - 2 * t)
        return w

    def faces_reached(self, surface: Surface) -> np.ndarray:
        """The chart's faces with a point the kernel may weigh (a superset, sorted): those
        with a corner closer to C than the radius plus their own longest edge (in the chart
        for the chart distance, in space for the straight and geodesic ones, never
        shorter)."""
        chart, edit = self.chart, self.edit
        radius = kernel_reach(edit.kernel, edit.radius)
        if not np.isfinite(radius):
            return chart.faces
        rows = getattr(chart, "corner_rows", None)
        if self.distance == "surface" and rows is not None:
            # Distances per chart vertex, the nearest of each face's corners.
            d = chart.vertex_coords - self.center[:2]
            d2 = np.einsum("vx,vx->v", d, d)
            near = np.sqrt(np.minimum(np.minimum(d2[rows[:, 0]], d2[rows[:, 1]]),
                                      d2[rows[:, 2]]))
            edge = chart.edge_lengths
        else:
            if self.distance == "surface":
                corners, centre = chart.corners, self.center[:2]
            else:
                corners = surface.positions[surface.faces[chart.faces]]
                centre = np.asarray(edit.center)
            d = corners - centre
            near = np.sqrt(np.einsum("fkx,fkx->fk", d, d).min(axis=1))
            edge = np.max([np.linalg.norm(corners[:, a] - corners[:, b], axis=1)
                           for a, b in ((0, 1), (1, 2), (2, 0))], axis=0)
        return chart.faces[near < radius * (1 + 1e-9) + edge]

    def prepare_taper(self, surface: Surface) -> None:
        """Set the taper (see :meth:`weights`): its sources are the untrusted faces the
        kernel weighs (there the warp would tear), its width β starts from the largest move
        and shrinks to the largest move within β of them (a few fixed-point rounds)."""
        if not getattr(self.chart, "untrusted", 0):
            return
        # Untrusted faces with a corner the kernel weighs (chart distance; for the straight
        # and geodesic distances every untrusted face counts).
        c = self.chart.untrusted_corners_coords()
        if self.distance == "surface" and np.isfinite(kernel_reach(self.edit.kernel,
                                                                   self.edit.radius)):
            d = np.linalg.norm(c - self.center[:2], axis=2).min(axis=1)
            which = np.flatnonzero(d < self.edit.radius * (1 + 1e-9))
        else:
            which = np.arange(len(c))
        if not len(which):
            return
        self.corner_away = self.chart.untrusted_corner_distances(which)
        verts = self.chart.vertex_points()
        coords = self.chart.coords(verts)
        inside = np.isfinite(coords).all(axis=1)
        verts, coords = verts.take(inside), coords[inside]
        w = self.weights(verts, coords, surface, taper=False)
        move = w * np.linalg.norm(self.edit.step(coords, self.center), axis=1)
        away = self.chart.untrusted_distance(verts, self.corner_away)
        width = TAPER_WIDTH * float(move.max(initial=0.0))
        for _ in range(4):
            near = away < width
            width = TAPER_WIDTH * float(move[near].max(initial=0.0))
        # Never at the kernel's centre: a drag's B shows exactly what A showed (where the
        # surface folds away from the chart closer than that, the taper may fold instead;
        # the soundness report shows it).
        centre = surface.project(np.asarray(self.edit.center, np.float64)[None])
        at_centre = float(self.chart.untrusted_distance(centre, self.corner_away)[0])
        self.taper = min(width, at_centre)


_PLACED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: Placed edits kept per surface (a drag in progress makes one per move); those whose
#: charts the surface let go of (its chart budget) go too.
PLACED_CACHE = 64
#: Per surface, each edit's footprint: a ball in space holding every point it moves. Kept
#: for every edit ever placed (four numbers each), so that an edit far from some points
#: never needs its chart again for them (a long session's old edits, their charts evicted).
_FOOTPRINTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def footprint(edit: Edit, surface: Surface) -> tuple[np.ndarray, float]:
    """A ball ``(centre, radius)`` in space outside which the edit moves nothing (made when
    first asked for, kept for good)."""
    known = _FOOTPRINTS.setdefault(surface, {})
    hit = known.get(edit)
    if hit is None:
        hit = known[edit] = _footprint(place(edit, surface), surface)
    return hit


def _footprint(placed: Placed, surface: Surface) -> tuple[np.ndarray, float]:
    edit = placed.edit
    if not np.isfinite(kernel_reach(edit.kernel, edit.radius)):
        return np.asarray(edit.origin, np.float64), np.inf
    if placed.distance != "surface" or not hasattr(placed.chart, "faces"):
        # d >= |X - C| for the straight, geodesic and great-circle distances.
        return np.asarray(edit.center, np.float64), edit.radius * (1 + 1e-9)
    # The chart's vertices within the radius (and a triangle's reach more) of C in the chart.
    chart = placed.chart
    topo = chart.topology
    d = np.linalg.norm(chart.vertex_coords - placed.center[:2], axis=1)
    slack = 2 * float(chart.edge_lengths.max(initial=0.0))
    inside = chart.vertices[d < edit.radius + slack]
    centre = np.asarray(edit.center, np.float64)
    far = np.linalg.norm(topo.positions[inside] - centre, axis=1).max(initial=0.0)
    return centre, float(far) + slack + 1e-12 * surface.size


def may_move(edit: Edit, points: SurfacePoints, surface: Surface) -> np.ndarray | None:
    """Indices of ``points`` the edit may move, inside its :func:`footprint` (None: all of
    them, or not known cheaply)."""
    centre, radius = footprint(edit, surface)
    if not np.isfinite(radius):
        return None
    return np.flatnonzero(squared_distances(points.p, centre) <= radius * radius)


def squared_distances(p: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """``|p - centre|^2`` for each row of ``(N, 3)`` ``p``, a block of rows at a time (the
    differences whole are 24 bytes a row: 24 MB at 1e6 vertices; each row's value is the
    same either way)."""
    out = np.empty(len(p))
    for at in range(0, len(p), 1 << 16):
        d = p[at:at + (1 << 16)] - centre
        out[at:at + len(d)] = np.einsum("ij,ij->i", d, d)
    return out


def place(edit: Edit, surface: Surface) -> Placed:
    """The edit's chart, grown until it holds everything the edit reaches and looks up.

    For the chart distance that is :meth:`~.base.Edit.reach` from the origin; for the
    Euclidean and geodesic ones the chart grows until the kernel is zero all along its border
    (so that the warp is continuous there) and holds the moves of every vertex it weighs.

    Raises
    ------
    ShadeEditError
        If the kernel's centre is not on the part of the surface the origin is on.
    """
    memo = _PLACED.setdefault(surface, OrderedDict())
    hit = memo.get(edit)
    if hit is not None:
        memo.move_to_end(edit)
        return hit
    distance = edit.distance or surface.default_distance
    center_point = np.asarray(edit.center, np.float64)[None]
    unbounded = not np.isfinite(kernel_reach(edit.kernel, edit.radius))
    start = np.linalg.norm(np.subtract(edit.center, edit.origin))
    reach = np.inf if unbounded else CHART_MARGIN * (start + edit.radius)
    center_sp = surface.project(center_point)
    while True:
        # A chart about to be built (the first, or a larger one where the last fell short):
        # old charts go first, and the placed edits holding them, the last one included.
        chart = placed = None
        surface.make_room_for_chart(edit.origin, edit.axis, reach)
        _drop_unkept(memo, surface)
        chart = surface.chart(edit.origin, edit.axis, reach)
        c = chart.coords(center_sp)[0]
        if not np.isfinite(c).all():
            if np.isinf(chart.radius):
                raise ShadeEditError(
                    f"{edit.type}: {np.round(center_point[0], 4).tolist()} is not on the part"
                    f" of {surface!r} that {np.round(edit.origin, 4).tolist()} is on (an edit"
                    " moves shading along the surface)")
            reach = 2 * reach
            continue
        placed = Placed(edit, chart, c, distance)
        if unbounded:
            need = np.inf
        elif distance == "surface":
            need = edit.reach(c)
        else:
            border = chart.border_points()
            if placed.weights(border, chart.coords(border), surface).any():
                need = 2 * chart.radius
            else:
                verts = chart.vertex_points()
                coords = chart.coords(verts)
                w = placed.weights(verts, coords, surface)
                far = np.linalg.norm(coords[w > 0], axis=1).max() if (w > 0).any() else 0.0
                need = far + edit.step_bound(c)
        if chart.radius >= need or np.isinf(chart.radius):
            break
        reach = max(2 * reach, CHART_MARGIN * need)
    placed.prepare_taper(surface)
    memo[edit] = placed
    _evict(memo)
    _drop_unkept(memo, surface)
    return placed


def _drop_unkept(memo: OrderedDict, surface: Surface) -> None:
    """Drop the placed edits whose charts the surface let go of (its budget is the one
    that counts: an evicted chart must not stay alive through them)."""
    for edit in list(memo):
        if not surface.keeps_chart(memo[edit].chart):
            del memo[edit]


def _evict(memo: OrderedDict) -> None:
    """Drop the least recently used placed edits beyond the count."""
    while len(memo) > PLACED_CACHE:
        memo.popitem(last=False)


def edit_weights(edit: Edit, points: SurfacePoints, surface: Surface) -> np.ndarray:
    """w(d(X, C)) of ``edit`` at surface points (zero where it does not reach)."""
    placed = place(edit, surface)
    return placed.weights(points, placed.chart.coords(points), surface)


def warp(edit: Edit, points: SurfacePoints, surface: Surface,
         near: bool = False) -> SurfacePoints:
    r""":math:`W(X) = c^{-1}(c(X) + w(d(X, C))\,\mathrm{step}(c(X)))`; X itself where w = 0.

    For a drag, the step is c(A) - c(B): equations (1) and (2) in the drag's chart. Returning
    X exactly (not a round trip through the chart) where the weight vanishes keeps the rest of
    the object bit for bit unchanged. ``near``: the points are known to lie where the edit
    reaches (its faces), so its footprint need not sort them out first (the same result).
    """
    out = points.copy()
    inside = None if near else may_move(edit, points, surface)
    if inside is not None and not len(inside):
        return out  # too far for the edit to reach: not even its chart is needed
    placed = place(edit, surface)
    candidates = points if inside is None else points.take(inside)
    index = np.flatnonzero(placed.chart.covers(candidates))
    if inside is not None:
        index = inside[index]
    if not len(index):
        return out
    sub = points.take(index)
    coords = placed.chart.coords(sub)
    moved, carried = carry(placed, sub, coords, placed.weights(sub, coords, surface))
    if len(moved):
        out.put(index[moved], carried)
    return out


def carry(placed: Placed, points: SurfacePoints, coords: np.ndarray, w: np.ndarray):
    """The points of ``points`` that the edit moves (indices) and where they go, given their
    chart coordinates and weights."""
    move = w[:, None] * placed.edit.step(coords, placed.center)
    moved = np.flatnonzero(np.any(move != 0, axis=1))
    if not len(moved):
        return moved, None
    return moved, placed.chart.carry(points.take(moved), coords[moved], move[moved])


def lookup_sequential(edits, points: SurfacePoints, surface: Surface) -> SurfacePoints:
    r""":math:`L = W_1 \circ \dots \circ W_n`: apply the newest edit first."""
    for edit in reversed(edits):
        points = warp(edit, points, surface)
    return points


def lookup_paper(edits, points: SurfacePoints, surface: Surface) -> SurfacePoints:
    r"""Equation (1) literally: every edit's move weighed and computed at X, then made.

    On surfaces whose charts are space (the sphere) the moves add up in space and one
    projection follows; on meshes each is made along the surface in its own chart in turn.
    """
    edits = list(edits)
    moves = []
    for edit in edits:
        inside = may_move(edit, points, surface)
        if inside is not None and not len(inside):
            continue
        placed = place(edit, surface)
        coords = placed.chart.coords(points)
        w = placed.weights(points, coords, surface)
        step = np.zeros_like(coords)
        ok = w > 0
        if ok.any():
            step[ok] = w[ok, None] * edit.step(coords[ok], placed.center)
        moves.append((placed, step))
    if surface.charts_in_space:
        total = sum((pl.chart.to_space(step) for pl, step in moves), np.zeros_like(points.p))
        moved = np.flatnonzero(np.any(total != 0, axis=1))
        out = points.copy()
        if len(moved):
            q = surface.project(points.p[moved] + total[moved])
            ok = np.isfinite(q.p).all(axis=1)  # no nearest point (a sphere's centre): keep X
            out.put(moved[ok], q.take(ok))
        return out
    out = points.copy()
    for placed, step in reversed(moves):
        moved = np.flatnonzero(np.any(step != 0, axis=1))
        if not len(moved):
            continue
        sub = out.take(moved)
        coords = placed.chart.coords(sub)
        inside = np.isfinite(coords).all(axis=1)
        if inside.any():
            rows = moved[inside]
            out.put(rows, placed.chart.carry(sub.take(inside), coords[inside],
                                             step[moved][inside]))
    return out


def lookup(edits, points: SurfacePoints, surface: Surface, mode: str = "sequential"):
    """L(X) at surface points, exactly, for a stack (oldest first) in ``mode``."""
    fn = lookup_sequential if mode == "sequential" else lookup_paper
    return fn(list(edits), points, surface)
