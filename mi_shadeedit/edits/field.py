r"""The lookup of an edit stack on a mesh, as the renderer shows it: per vertex and per lattice.

A :class:`LookupField` keeps, for the stacks a session shows, L and the normal there at every
vertex, and the sample lattices of the faces where the corners' interpolation is not the
lookup (:mod:`.lattice`). Together they are the lookup the renderer interpolates.

Sequential stacks are built one edit at a time, each on the stored lookup of the stack below
it (*folding*): :math:`L_n(X) = L_{n-1}(W_n(X))` with W_n exact (a walk in its chart) and
:math:`L_{n-1}` read from its stored vertices and lattices, by the renderer's own rule, at
the surface point W_n(X). A step therefore costs what the newest edit reaches, however many
edits lie below it, and it is exact to the lattices' tolerance: the older edits are what the
user saw. The first edit on an unedited mesh is exact outright. A stack whose states are not
kept (after loading an edit file, or undoing far back) is rebuilt the same way from the
longest kept one, so it is the same lookup, bit for bit, however it was reached.

Paper-mode stacks (the literal sum of equation (1)) do not compose: they are evaluated
through every edit at each point.

A state made for a drag in progress (``exact=False``) has its vertices but no lattices yet;
asking for it exactly later adds them.
"""

from __future__ import annotations

import operator
import weakref
from dataclasses import dataclass, replace
from itertools import islice

import numpy as np

from ..geometry import Surface, SurfacePoints
from .base import Edit
from .evaluate import carry, lookup, may_move, place, squared_distances, warp
from .lattice import Lattice, is_member, refine, sample_at
from .weights import reach as kernel_reach

#: Faces a bounded temporary covers at a time.
BLOCK = 1 << 16

__all__ = ["LookupField", "State", "changed_rows"]


class StackKey(tuple):
    """A stack's key ``(mode, *edits)`` that is hashed once: late in a session it holds
    hundreds of edits, and a move looks states up by it many times."""

    def __hash__(self) -> int:
        held = self.__dict__.get("hash")
        if held is None:
            held = self.__dict__["hash"] = tuple.__hash__(self)
        return held

    def __reduce__(self):
        return StackKey, (tuple(self),)  # not the hash: strings hash anew in each process


class State:
    """The lookup of one edit stack: positions and normals at every vertex, and lattices.

    Attributes
    ----------
    key
        ``(mode, *edits)``; ``()`` for no edit.
    p, n
        ``(V, 3)`` looked-up positions and unit normals (object space).
    lattice
        The sample lattices, or None where not made yet (a drag in progress).
    base_key
        The stack without its newest edit (None: not made from it).
    reached
        Vertices where this state differs from the base's.
    faces
        Faces whose lookup may differ from the base's (the newest edit reaches them; made
        with the lattices).

    A state is 48 bytes a vertex (48 MB at 1e6 vertices), and the states of neighbouring
    stacks differ in few rows. So the field makes a new one as its base's values with the rows
    its newest edit reached replaced (``_over``), and makes it whole, when it becomes a base
    itself, in its base's arrays where nothing else has seen those (:meth:`lend`): the base
    then holds only its own rows. ``p`` and ``n`` give any state's values whole, bit for bit
    (a copy, made once, for one that has none); :meth:`take` reads rows without that copy.
    """

    def __init__(self, key: tuple, p: np.ndarray | None, n: np.ndarray | None,
                 lattice: Lattice | None, base_key: tuple | None = None,
                 reached: np.ndarray | None = None, faces: np.ndarray | None = None):
        self.key, self.lattice = key, lattice
        self.base_key, self.reached, self.faces = base_key, reached, faces
        self._p, self._n = p, n
        #: ``(other, rows, p_rows, n_rows)``: this state's values are ``other``'s with
        #: ``rows`` replaced (after :meth:`lend`; None while it holds its own arrays).
        self._over: tuple | None = None
        #: Whether its arrays were handed out (``p``, ``n``): then they are never lent.
        self._seen = False

    @property
    def exact(self) -> bool:
        """Whether its lattices are made."""
        return self.lattice is not None

    @property
    def whole(self) -> bool:
        """Whether it holds its own arrays (not lent to another state)."""
        return self._over is None

    @property
    def p(self) -> np.ndarray:
        self._own()
        self._seen = True
        return self._p

    @property
    def n(self) -> np.ndarray:
        self._own()
        self._seen = True
        return self._n

    def take(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(p[index], n[index])`` (copies), without making a lent state whole."""
        chain, state = self._chain()
        p, n = state._p[index], state._n[index]
        if chain:
            index = np.asarray(index)
            for other in reversed(chain):  # from the whole one back to this one
                _, rows, p_rows, n_rows = other._over
                at = np.searchsorted(rows, index)
                hit = at < len(rows)
                hit[hit] = rows[at[hit]] == index[hit]
                p[hit], n[hit] = p_rows[at[hit]], n_rows[at[hit]]
        return p, n

    def lend(self, to: State, rows: np.ndarray, p_rows: np.ndarray,
             n_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Give this state's arrays to ``to``, which differs from it in the sorted ``rows``
        (taking the values ``p_rows``, ``n_rows`` there); this state keeps its own rows.
        Returns those kept rows ``(p, n)``."""
        p, n = self._p, self._n
        mine = p[rows], n[rows]
        p[rows], n[rows] = p_rows, n_rows
        to._p, to._n, to._over = p, n, None
        self._p = self._n = None
        self._over = (to, rows, *mine)
        return mine

    def _chain(self) -> tuple[list[State], State]:
        """The lent states from this one to the whole one they rest on, and that one."""
        chain, state = [], self
        while state._over is not None:
            chain.append(state)
            state = state._over[0]
        return chain, state

    def _own(self) -> None:
        """Hold its own arrays again (a copy of the whole one it rests on, rows restored)."""
        if self._over is None:
            return
        chain, state = self._chain()
        p, n = state._p.copy(), state._n.copy()
        for other in reversed(chain):
            _, rows, p_rows, n_rows = other._over
            p[rows], n[rows] = p_rows, n_rows
        self._p, self._n, self._over = p, n, None


@dataclass(eq=False)
class _Delta:
    """A kept state stored as another kept one (``anchor``) with some rows replaced: a state
    is 48 bytes a vertex, the rows where two neighbouring stacks differ are few.

    Its lattices likewise: with ``lattice_faces`` set, ``lattice`` holds only this state's
    lattices on those faces (the faces where it and its anchor differ); on the others they
    are the anchor's. None: ``lattice`` is this state's own, whole.
    """

    key: tuple
    anchor: tuple
    rows: np.ndarray
    p: np.ndarray
    n: np.ndarray
    lattice: Lattice | None
    base_key: tuple | None
    reached: np.ndarray | None
    faces: np.ndarray | None
    lattice_faces: np.ndarray | None = None

    def whole_lattice(self, anchor: Lattice | None) -> Lattice | None:
        """This state's lattices, given its anchor's (bit for bit what they were)."""
        if self.lattice_faces is None:
            return self.lattice
        # The part replaces exactly the faces where the two differ (none by its own
        # ``checked``), and the result is checked as this state's lattices were.
        part = self.lattice
        merged = Lattice.merge(anchor, replace(part, checked=part.faces[:0]),
                               drop=self.lattice_faces)
        return replace(merged, checked=part.checked)


class LookupField:
    """L and the normal there, per vertex and per lattice, for any stack of edits.

    Parameters
    ----------
    surface
        The surface the lookups lie on.
    rest
        The vertices X as surface points.
    rest_normals
        The shape's own vertex normals: an unedited vertex keeps its normal bit for bit.
    faces
        ``(F, 3)`` the mesh's triangles (lattices are per triangle).
    """

    #: How many recent stacks keep their lookup (besides the unedited one) ...
    CACHED_STATES = 4
    #: ... and how many of those, the most recently used (a drag in progress: its base and
    #: its newest move), are kept whole; the others as the rows where they differ from one
    #: of those (:class:`_Delta`), made whole again, bit for bit, when asked for.
    WHOLE_STATES = 2
    #: ... and how many while a state is made from the newest (its base, when it is kept).
    WHOLE_WHILE_EXTENDING = 1

    def __init__(self, surface: Surface, rest: SurfacePoints, rest_normals: np.ndarray,
                 faces: np.ndarray):
        self.surface = surface
        self.rest = rest
        faces = np.asarray(faces)
        self.faces = faces if faces.dtype in (np.int32, np.int64) else faces.astype(np.int64)
        # The longest edge, the lattices' jump rule, is made for the faces asked about (a
        # stored one is 8 bytes a face: 16 MB at 1e6 vertices); here only its maximum.
        self._max_edge = max((float(self.edge_of(np.arange(at, min(at + BLOCK, len(faces))))
                                    .max(initial=0.0))
                              for at in range(0, len(faces), BLOCK)), default=0.0)
        empty = State((), rest.p, np.asarray(rest_normals, np.float64), Lattice.empty())
        self._cache: dict[tuple, State | _Delta] = {(): empty}
        self._recent: list[tuple] = []  # cached stacks but the empty one, oldest use first

    def edge_of(self, faces: np.ndarray) -> np.ndarray:
        """The longest edge of each of the triangles ``faces`` (the lattices' jump rule)."""
        out = np.zeros(len(faces))
        for at in range(0, len(faces), BLOCK):  # a block's corners (a big edit's: 40 MB)
            corners = self.rest.p[self.faces[faces[at:at + BLOCK]]]
            out[at:at + BLOCK] = np.max([np.linalg.norm(corners[:, a] - corners[:, b], axis=1)
                                         for a, b in ((0, 1), (1, 2), (2, 0))], axis=0)
        return out

    # ------------------------------------------------------------ interface
    def evaluate(self, drags, mode: str = "sequential", exact: bool = True):
        """Looked-up positions and normals ``(V, 3)`` for the stack ``drags`` (oldest first)."""
        state = self.state(drags, mode, exact)
        return state.p, state.n

    def state(self, drags, mode: str = "sequential", exact: bool = True) -> State:
        """The lookup of a stack (kept for the next few asks; see :func:`changed_rows`).

        With ``exact`` false its lattices may be left out (a drag in progress: the faces
        the newest edit reaches then show their corners' interpolation).
        """
        key = self._key(mode, drags)
        cached = self._kept(key)
        if cached is not None:
            self._touch(key)
            self._compact()
            if exact and not cached.exact:
                cached = self._add_lattices(cached)
            return cached
        if mode == "paper":
            state = self._paper(key)
        else:
            # From the longest stack below this one that is kept, one edit at a time.
            start = len(drags) - 1
            below = self._key(mode, drags[:start])
            while start > 0 and below not in self._cache:
                start -= 1
                below = self._key(mode, drags[:start])
            base = self._kept(below) if start else self._cache[()]
            self._touch(base.key)  # the base of a drag in progress stays whole
            for k in range(start + 1, len(drags) + 1):
                if not base.exact:
                    base = self._add_lattices(base)
                # Only the base whole while its copy is made: otherwise the peak holds one
                # whole state more than are kept (48 MB at 1e6 vertices).
                self._compact(0 if base.key == () else self.WHOLE_WHILE_EXTENDING)
                last = k == len(drags)
                base = self._extend(self._settle(base),
                                    key if last else StackKey((mode, *drags[:k])),
                                    exact or not last)
                self._remember(base)
            state = base
        self._remember(state)
        return state

    def reachable(self, edit: Edit) -> np.ndarray:
        """Indices of the vertices the edit may weigh (a superset): on a mesh the chart's
        vertices within the kernel's radius of its centre in the chart (all of the chart's
        for a straight or geodesic distance)."""
        return self._reach(edit)[0]

    def _reach(self, edit: Edit) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`reachable` and, on a mesh chart, their chart coordinates (else None)."""
        placed = place(edit, self.surface)
        chart = placed.chart
        if getattr(chart, "mesh_vertices", None) is None:
            # A chart in space (the sphere's): only the vertices in the edit's footprint,
            # not the whole mesh, every move of a drag.
            inside = may_move(edit, self.rest, self.surface)
            if inside is None:
                return np.flatnonzero(chart.covers(self.rest)), None
            return inside[chart.covers(self.rest.take(inside))], None
        vertices, coords = self._chart_vertices(chart)
        if placed.distance == "surface" and np.isfinite(kernel_reach(edit.kernel, edit.radius)):
            within = edit.radius * (1 + 1e-9)
            d = coords - np.asarray(placed.center, np.float64)[:2]
            near = np.flatnonzero(np.einsum("ij,ij->i", d, d) < within * within)
            return vertices[near], coords[near]
        return vertices, coords

    def _chart_vertices(self, chart) -> tuple[np.ndarray, np.ndarray]:
        """The mesh's own vertices a chart covers (sorted) and their chart coordinates: made
        once per chart, as every move of a drag in progress asks again (kept on the chart
        and counted in its memory)."""
        held = getattr(chart, "_field_vertices", None)
        if held is None or held[0]() is not self:
            vertices = chart.mesh_vertices()
            vertices = vertices[chart.covers(self.rest.take(vertices))]
            coords = chart.coords(self.rest.take(vertices))
            held = chart._field_vertices = (weakref.ref(self), vertices, coords)
            chart.add_nbytes(vertices.nbytes + coords.nbytes)
        return held[1], held[2]

    def faces_reached(self, edit: Edit) -> np.ndarray:
        """The faces with a point the edit may weigh (a superset, sorted)."""
        from ..geometry.mesh import triangle_distance

        placed = place(edit, self.surface)
        if hasattr(placed.chart, "faces"):
            return placed.faces_reached(self.surface)
        # A mesh edited as a sphere: its triangles within the radius in space (the straight
        # and great-circle distances are never shorter).
        radius = kernel_reach(edit.kernel, edit.radius)
        if not np.isfinite(radius):
            return np.arange(len(self.faces))
        # Every point of a triangle is within its longest edge of each corner: the corners'
        # distances pick a few candidates cheaply, the exact distance decides among them.
        centre = np.asarray(edit.center, np.float64)
        reach = radius * 1.001 + self._max_edge
        near = squared_distances(self.rest.p, centre) < reach * reach
        # A block of faces at a time: np.take makes int32 faces intp first (48 MB).
        candidates = np.concatenate([
            at + np.flatnonzero(near[self.faces[at:at + BLOCK]].any(axis=1))
            for at in range(0, len(self.faces), BLOCK)] or [np.zeros(0, np.int64)])
        keep = np.zeros(len(candidates), bool)
        for at in range(0, len(candidates), 1 << 16):  # bounded temporaries
            part = candidates[at:at + (1 << 16)]
            keep[at:at + len(part)] = triangle_distance(self.rest.p[self.faces[part]],
                                                        centre) < radius * 1.001
        return candidates[keep]

    def point_normals(self, points: SurfacePoints, index: np.ndarray) -> np.ndarray:
        """Normals at looked-up points of the vertices ``index``; unmoved ones keep theirs."""
        rest_normals = self._cache[()]._n
        if not len(index):
            return np.zeros((0, 3))
        n = self.surface.normal(points)
        unmoved = np.all(points.p == self.rest.p[index], axis=1)
        n[unmoved] = rest_normals[index[unmoved]]
        return n

    # ------------------------------------------------------------ folding
    def fold(self, points: SurfacePoints, base: State) -> tuple[np.ndarray, np.ndarray]:
        r"""The stored lookup of ``base`` at surface points: its vertices' values blended in
        each triangle, or its lattice where the triangle has one (the renderer's rule)."""
        if base.key == ():  # nothing below: the surface itself
            return points.p.copy(), self.surface.normal(points)
        base = self._settle(base)
        p, n = self.surface.fold(points, base._p, base._n)
        lattice = base.lattice
        if lattice is not None and len(lattice):
            fine = np.flatnonzero(is_member(points.face, lattice.faces))
            if len(fine):
                face = points.face[fine]
                p[fine], n[fine] = sample_at(lattice, face, points.bary[fine],
                                             self.edge_of(face))
        return p, n

    def _extend(self, base: State, key: tuple, exact: bool) -> State:
        """The stack ``key`` from ``base``, the state of all but its newest edit."""
        mode, drags = key[0], key[1:]
        newest = drags[-1]
        candidates, coords = self._reach(newest)
        placed = place(newest, self.surface)
        sub = self.rest.take(candidates)
        if coords is None:
            coords = placed.chart.coords(sub)
        moved, carried = carry(placed, sub, coords, placed.weights(sub, coords, self.surface))
        reached = candidates[moved]
        if len(reached) > 1 and not (reached[1:] > reached[:-1]).all():
            order = np.argsort(reached, kind="stable")  # rows are looked up sorted
            reached, carried = reached[order], carried.take(order)
        looked = None
        if not len(reached):
            p, n = np.zeros((0, 3)), np.zeros((0, 3))
        elif self.surface.can_fold:
            p, n = ((carried.p, self.point_normals(carried, reached)) if base.key == ()
                    else self.fold(carried, base))
        else:  # a sphere: its lookup is cheap, evaluated through every older edit
            # (L = W_1 o ... o W_n: the newest edit's move is ``carried``)
            looked = _lookup_in_blocks(drags[:-1], carried, self.surface, mode)
            p, n = looked.p, self.point_normals(looked, reached)
        # The base's values with the reached rows replaced: not a copy of the base (48 MB
        # at 1e6 vertices, and a drag in progress makes one each move).
        state = State(key, None, None, None, base.key, reached)
        state._over = (base, reached, p, n)
        # The vertices' temporaries go before the lattices' own (tens of MB on a big edit).
        del candidates, coords, sub, moved, carried, looked
        return self._add_lattices(state, base) if exact else state

    def _add_lattices(self, state: State, base: State | None = None) -> State:
        """``state`` with its lattices: the base's, those of the faces the newest edit
        reaches made anew (kept in the cache in its place)."""
        if state.key == ():
            return state
        mode, drags = state.key[0], state.key[1:]
        if base is None:
            base = self.state(drags[:-1], mode, exact=True) if len(drags) > 1 else \
                self._cache[()]
        newest = drags[-1]
        faces = self.faces_reached(newest)
        surface, rest, all_faces = self.surface, self.rest, self.faces

        def evaluate(face, bary):
            x = np.einsum("ij,ijk->ik", bary, rest.p[all_faces[face]])
            if not surface.can_fold:  # a sphere: through every edit, on the sphere
                looked = lookup(drags, SurfacePoints(surface.project(x).p), surface, mode)
                return looked.p, surface.normal(looked)
            moved = warp(newest, SurfacePoints(x, face.copy(), bary.copy()), surface,
                         near=True)  # the faces it reaches
            return self.fold(moved, base)

        # Faces with a lattice below have a stored lookup of their own along their edges.
        private = np.zeros(len(all_faces), bool)
        if base.lattice is not None:
            private[base.lattice.faces] = True
        fresh = refine(faces, lambda part: state.take(all_faces[part]), None, evaluate,
                       self.edge_of(faces), surface.size, shared=(all_faces, private))
        # The state itself becomes exact (a second state on the same arrays could see them
        # change when one is lent).
        state.lattice = Lattice.merge(base.lattice, fresh, drop=faces)
        state.faces = faces
        return state

    def _paper(self, key: tuple) -> State:
        """A paper-mode stack, through every edit at each point (it does not compose)."""
        mode, drags = key[0], key[1:]
        mask = np.zeros(len(self.rest), bool)
        faces = np.zeros(len(self.faces), bool)
        for edit in drags:
            mask[self.reachable(edit)] = True
            faces[self.faces_reached(edit)] = True
        index = np.flatnonzero(mask)
        looked = lookup(drags, self.rest.take(index), self.surface, mode)
        p, n = self._cache[()].p.copy(), self._cache[()].n.copy()
        p[index], n[index] = looked.p, self.point_normals(looked, index)
        surface, rest, all_faces = self.surface, self.rest, self.faces
        faces = np.flatnonzero(faces)

        def evaluate(face, bary):
            x = np.einsum("ij,ijk->ik", bary, rest.p[all_faces[face]])
            points = (SurfacePoints(x, face.copy(), bary.copy()) if surface.can_fold
                      else SurfacePoints(surface.project(x).p))
            out = lookup(drags, points, surface, mode)
            return out.p, surface.normal(out)

        corners = all_faces[faces]
        lattice = refine(faces, p[corners], n[corners], evaluate, self.edge_of(faces),
                         surface.size)
        return State(key, p, n, lattice)

    # ------------------------------------------------------------ caching
    def _key(self, mode: str, drags) -> tuple:
        """The key of the stack ``drags``: the very key of a kept state where one holds these
        edits (a new key hashes every edit of its stack, hundreds late in a session, and
        each move of a drag asks for its stack and the one below it several times)."""
        if not len(drags):
            return ()
        size = len(drags) + 1
        for key in reversed(self._recent):
            if len(key) == size and key[0] == mode and all(map(operator.is_, drags,
                                                               islice(key, 1, None))):
                return key
        return StackKey((mode, *drags))

    def _kept(self, key: tuple) -> State | None:
        """The kept state of ``key``, whole (None: not kept)."""
        entry = self._cache.get(key)
        if isinstance(entry, _Delta):
            chain = [entry]
            anchor = self._cache[entry.anchor]
            while isinstance(anchor, _Delta):
                chain.append(anchor)
                anchor = self._cache[anchor.anchor]
            p, n = anchor.take(np.arange(len(self.rest)))
            lattice = anchor.lattice
            for delta in reversed(chain):  # from the whole one down to this one
                p[delta.rows], n[delta.rows] = delta.p, delta.n
                lattice = delta.whole_lattice(lattice)
            entry = State(key, p, n, lattice, entry.base_key, entry.reached, entry.faces)
            self._cache[key] = entry
        return entry

    def _as_delta(self, state: State, whole: set) -> _Delta | None:
        """``state`` as the rows where it differs from a whole kept state next to it: its
        base (it differs in the rows its newest edit reached) or a state made from it (in
        those that one reached). None: no such state is kept whole."""
        def delta(anchor, rows, faces):
            # The lattices too, as the part on the faces where the two differ, where both
            # have theirs (those of a drag in progress are not made).
            mine, theirs = state.lattice, self._cache[anchor].lattice
            if mine is None or theirs is None or faces is None:
                return _Delta(state.key, anchor, rows, *state.take(rows), mine,
                              state.base_key, state.reached, state.faces)
            part = mine._subset(is_member(mine.faces, faces), mine.checked)
            return _Delta(state.key, anchor, rows, *state.take(rows), part,
                          state.base_key, state.reached, state.faces, faces)

        if state.reached is not None and (state.base_key in whole or state.base_key == ()):
            return delta(state.base_key, state.reached, state.faces)
        for key in whole:
            child = self._cache.get(key)
            if isinstance(child, State) and child.base_key == state.key \
                    and child.reached is not None:
                return delta(key, child.reached, child.faces)
        return None

    def _touch(self, key: tuple) -> None:
        if key != () and key in self._recent:
            self._recent.remove(key)
            self._recent.append(key)

    def _remember(self, state: State) -> None:
        # Least recently used go first: the base of a drag in progress is used by every move,
        # so it stays, with the last few stacks for undo and redo. Each state holds 48 bytes
        # a vertex (48 MB at 1e6 vertices) and its lattices: few are kept. The empty stack
        # always stays.
        if state.key == ():
            return
        self._cache[state.key] = state
        if state.key in self._recent:
            self._recent.remove(state.key)
        self._recent.append(state.key)
        while len(self._recent) > self.CACHED_STATES:
            self._forget(self._recent.pop(0))
        self._compact()

    def _compact(self, whole_count: int | None = None) -> None:
        """Keep whole only the :data:`WHOLE_STATES` (or ``whole_count``) most recently used
        states."""
        count = self.WHOLE_STATES if whole_count is None else min(whole_count,
                                                                  self.WHOLE_STATES)
        older = self._recent[:max(len(self._recent) - count, 0)]
        whole = {k for k in self._recent[len(older):] if isinstance(self._cache.get(k), State)}
        for key in older:
            entry = self._cache.get(key)
            if not isinstance(entry, State) or self._rested_on(entry):
                continue
            if not entry.exact:  # an earlier move of a drag in progress: not asked again
                self._recent.remove(key)
                self._forget(key)
                continue
            delta = self._as_delta(entry, whole)
            if delta is not None:
                self._cache[key] = delta

    def _rested_on(self, state: State) -> bool:
        """Whether another kept state is ``state``'s values with some rows replaced."""
        return any(isinstance(e, State) and e._over is not None and e._over[0] is state
                   for e in self._cache.values())

    def _settle(self, state: State) -> State:
        """``state`` holding its own arrays: made in those of the state it rests on where the
        field alone holds them (that one keeps its own rows), else a copy."""
        if state._over is not None:
            other, rows, p, n = state._over
            if (other.key != () and other.whole and not other._seen
                    and self._cache.get(other.key) is other):
                other.lend(state, rows, p, n)
            else:
                state._own()
        return state

    def _forget(self, key: tuple) -> None:
        """Drop a kept state, and those kept as rows of it."""
        entry = self._cache.pop(key, None)
        for other in [k for k, e in self._cache.items()
                      if (isinstance(e, _Delta) and e.anchor == key)
                      or (isinstance(e, State) and e._over is not None
                          and e._over[0] is entry)]:
            if other in self._recent:
                self._recent.remove(other)
            self._forget(other)


def _lookup_in_blocks(drags, points: SurfacePoints, surface: Surface,
                      mode: str) -> SurfacePoints:
    """:func:`lookup`, a block of :data:`~.lattice.CHUNK` points at a time: each point's
    lookup is its own, so the same values, with a block's temporaries (tens of arrays as
    long as the points: ~50 MB for a big edit at 1e6 vertices, through many edits)."""
    from .lattice import CHUNK

    if len(points) <= CHUNK:
        return lookup(drags, points, surface, mode)
    parts = [lookup(drags, points.take(np.arange(at, min(at + CHUNK, len(points)))),
                    surface, mode) for at in range(0, len(points), CHUNK)]
    joined = [None if getattr(parts[0], name) is None
              else np.concatenate([getattr(q, name) for q in parts])
              for name in ("p", "face", "bary")]
    return SurfacePoints(*joined)


def changed_rows(old: State | None, new: State) -> np.ndarray | None:
    """Vertices where ``new`` may differ from ``old``, from what each was extended from.

    A drag in progress moves (both extend one base: the union of their reached vertices), a
    new edit on top, or the newest one taken back. None: not related that way (compare all).
    """
    if old is None:
        return None
    if old.key == new.key:
        return np.zeros(0, np.int64) if old is new else None
    if new.reached is not None and new.base_key == old.key:
        return new.reached
    if old.reached is not None and old.base_key == new.key:
        return old.reached
    if (new.reached is not None and old.reached is not None
            and new.base_key == old.base_key):
        mask = np.zeros(len(new.p), bool)
        mask[old.reached] = True
        mask[new.reached] = True
        return np.flatnonzero(mask)
    return None
