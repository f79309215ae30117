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

:class:`LookupField` keeps L and the normal there at every vertex, for the stacks the session
shows. While the newest edit changes (a drag in progress follows the pointer), a state is
made from its base, the stack without the newest edit, in time that depends on the newest
edit's reach only: on a mesh the points the newest edit reaches are moved by it, and the
base's stored lookup is *folded* in, interpolated at where they went (exact wherever the
older edits are affine across a triangle, always for the first edit). :meth:`LookupField.exact`
then recomputes those rows through every edit, exactly; what the renderer finally shows, and
every saved image, is exact.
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
#: Placed edits kept per surface (a drag in progress makes one per move).
PLACED_CACHE = 64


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
    while len(memo) > PLACED_CACHE:
        memo.popitem(last=False)
    return placed


def edit_weights(edit: Edit, points: SurfacePoints, surface: Surface) -> np.ndarray:
    """w(d(X, C)) of ``edit`` at surface points (zero where it does not reach)."""
    placed = place(edit, surface)
    return placed.weights(points, placed.chart.coords(points), surface)


def warp(edit: Edit, points: SurfacePoints, surface: Surface) -> SurfacePoints:
    r""":math:`W(X) = c^{-1}(c(X) + w(d(X, C))\,\mathrm{step}(c(X)))`; X itself where w = 0.

    For a drag, the step is c(A) - c(B): equations (1) and (2) in the drag's chart. Returning
    X exactly (not a round trip through the chart) where the weight vanishes keeps the rest of
    the object bit for bit unchanged.
    """
    placed = place(edit, surface)
    out = points.copy()
    index = np.flatnonzero(placed.chart.covers(points))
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


# ----------------------------------------------------------------- per-vertex states
@dataclass
class _State:
    """The lookup of one edit stack at every vertex: positions and normals there."""

    key: tuple
    p: np.ndarray
    n: np.ndarray
    #: The stack without its newest edit, and the vertices where this state differs from
    #: that one's (None: computed from scratch).
    base_key: tuple | None = None
    reached: np.ndarray | None = None
    #: Rows computed by folding the base in (not yet through every edit exactly).
    folded: np.ndarray | None = None

    @property
    def exact(self) -> bool:
        return self.folded is None or len(self.folded) == 0


class LookupField:
    """L(X) and the normal there at every vertex of ``surface``, for any edit stack.

    Parameters
    ----------
    surface
        The surface the lookups lie on.
    rest
        The vertices X as surface points.
    rest_normals
        The shape's own vertex normals: an unedited vertex keeps its normal bit for bit.
    """

    #: How many recent edit stacks keep their lookup (besides the unedited one).
    CACHED_STATES = 3

    def __init__(self, surface: Surface, rest: SurfacePoints, rest_normals: np.ndarray):
        self.surface = surface
        self.rest = rest
        empty = _State((), rest.p, np.asarray(rest_normals, np.float64))
        self._cache: dict[tuple, _State] = {(): empty}
        self._recent: list[tuple] = []  # cached stacks but the empty one, oldest use first
        self._vertex_index = None

    def evaluate(self, drags, mode: str = "sequential", exact: bool = True):
        """Looked-up positions and normals ``(V, 3)`` for the stack ``drags`` (oldest first)."""
        state = self.state(drags, mode, exact)
        return state.p, state.n

    def state(self, drags, mode: str = "sequential", exact: bool = True) -> _State:
        """The cached lookup state of a stack (see :func:`changed_rows`).

        With ``exact`` false a state made from its base may fold the base in (fast, see the
        module notes); with ``exact`` its rows are all evaluated through every edit.
        """
        key = (mode, *drags) if drags else ()
        state = self._state(key)
        if exact and not state.exact:
            state = self._make_exact(state)
        return state

    def reachable(self, edit: Edit) -> np.ndarray:
        """Indices of the vertices the edit may weigh (a superset): on a mesh the chart's
        vertices within the kernel's radius of its centre in the chart (all of the chart's
        for a straight or geodesic distance)."""
        placed = place(edit, self.surface)
        chart = placed.chart
        vertices = getattr(chart, "mesh_vertices", None)
        if vertices is None:
            return np.flatnonzero(chart.covers(self.rest))
        within = None
        if placed.distance == "surface" and np.isfinite(kernel_reach(edit.kernel, edit.radius)):
            within = edit.radius * (1 + 1e-9)
        candidates = vertices(placed.center, within)
        return candidates[chart.covers(self.rest.take(candidates))]

    def point_normals(self, points: SurfacePoints, index: np.ndarray) -> np.ndarray:
        """Normals at looked-up points of the vertices ``index``; unmoved ones keep theirs."""
        rest_normals = self._cache[()].n
        if not len(index):
            return np.zeros((0, 3))
        n = self.surface.normal(points)
        unmoved = np.all(points.p == self.rest.p[index], axis=1)
        n[unmoved] = rest_normals[index[unmoved]]
        return n

    # ------------------------------------------------------------ caching
    def _state(self, key: tuple) -> _State:
        if key in self._cache:
            self._touch(key)
            return self._cache[key]
        mode, drags = key[0], key[1:]
        base_key = (mode, *drags[:-1]) if len(drags) > 1 else ()
        if base_key in self._cache:
            self._touch(base_key)  # the base of a drag in progress stays cached
            state = self._extend(self._cache[base_key], key)
        else:
            state = self._full(key)
        self._remember(state)
        return state

    def _touch(self, key: tuple) -> None:
        if key != ():
            self._recent.remove(key)
            self._recent.append(key)

    def _remember(self, state: _State) -> None:
        # Least recently used go first: the base of a drag in progress is used by every move,
        # so it stays, with the last few stacks for undo and redo. Each state holds 48 bytes
        # a vertex (48 MB at 1e6 vertices): few are kept. The empty stack always stays.
        self._cache[state.key] = state
        if state.key in self._recent:
            self._recent.remove(state.key)
        self._recent.append(state.key)
        while len(self._recent) > self.CACHED_STATES:
            old = self._recent.pop(0)
            self._cache.pop(old, None)

    def _full(self, key: tuple) -> _State:
        mode, drags = key[0], key[1:]
        index = self._touched(drags)
        sub = lookup(drags, self.rest.take(index), self.surface, mode)
        p, n = self._cache[()].p.copy(), self._cache[()].n.copy()
        p[index] = sub.p
        n[index] = self.point_normals(sub, index)
        return _State(key, p, n)

    def _touched(self, drags) -> np.ndarray:
        """Vertices any of ``drags`` may reach (in sequential mode, after the newer ones
        moved them: the union of the charts, which hold every point an edit looks up)."""
        if not drags:
            return np.zeros(0, np.int64)
        mask = np.zeros(len(self.rest), bool)
        for edit in drags:
            mask[self.reachable(edit)] = True
        return np.flatnonzero(mask)

    def _extend(self, base: _State, key: tuple) -> _State:
        """The stack ``key`` from the state of all but its newest edit."""
        mode, drags = key[0], key[1:]
        newest = drags[-1]
        candidates = self.reachable(newest)
        placed = place(newest, self.surface)
        sub = self.rest.take(candidates)
        coords = placed.chart.coords(sub)
        w = placed.weights(sub, coords, self.surface)
        moved, carried = carry(placed, sub, coords, w)
        reached = candidates[moved]
        p, n = base.p.copy(), base.n.copy()
        if not len(reached):
            return _State(key, p, n, base.key, reached, base.folded)
        if mode == "paper" or len(drags) > 1 and not self.surface.can_fold:
            # Exact: the older edits run on just these points.
            looked = lookup(drags, self.rest.take(reached), self.surface, mode)
            p[reached] = looked.p
            n[reached] = self.point_normals(looked, reached)
            folded = base.folded
        elif base.key == ():
            # The first edit: its own result is exact.
            p[reached] = carried.p
            n[reached] = self.point_normals(carried, reached)
            folded = base.folded
        else:
            p[reached], n[reached] = self.surface.fold(carried, base.p, base.n)
            folded = reached if base.folded is None else _union(base.folded, reached,
                                                                  len(self.rest))
        return _State(key, p, n, base.key, reached, folded)

    def _make_exact(self, state: _State) -> _State:
        """A new state for ``state``'s stack with its folded rows evaluated through every
        edit; it replaces ``state`` in the cache."""
        mode, drags = state.key[0], state.key[1:]
        rows = state.folded
        looked = lookup(drags, self.rest.take(rows), self.surface, mode)
        p, n = state.p.copy(), state.n.copy()
        p[rows] = looked.p
        n[rows] = self.point_normals(looked, rows)
        reached = rows if state.reached is None else _union(state.reached, rows, len(self.rest))
        exact = _State(state.key, p, n, state.base_key, reached)
        self._cache[state.key] = exact
        return exact


def changed_rows(old: _State | None, new: _State) -> np.ndarray | None:
    """Vertices where ``new`` may differ from ``old``, from what each was extended from.

    A drag in progress moves (both extend one base: the union of their reached vertices), a
    new edit on top, or the newest one taken back. None: not related that way (compare all).
    """
    if old is None:
        return None
    if old.key == new.key and old is new:
        return np.zeros(0, np.int64)
    if new.reached is not None and new.base_key == old.key:
        return new.reached
    if old.reached is not None and old.base_key == new.key:
        return old.reached
    if (new.reached is not None and old.reached is not None
            and new.base_key == old.base_key):
        n = max(int(old.reached.max(initial=-1)), int(new.reached.max(initial=-1))) + 1
        return _union(old.reached, new.reached, n)
    return None


def _union(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Sorted union of two index arrays below ``n`` (a mask: cheaper than sorting here)."""
    mask = np.zeros(n, bool)
    mask[a] = True
    mask[b] = True
    return np.flatnonzero(mask)
