r"""The edits being solved, per surface kind: how they reach the renderer and the gradient.

A :class:`Problem` holds the :class:`~.unknowns.Unknown` edits on top of the session's own
stack, one flat parameter vector :math:`\theta` for all of them, and two operations per
surface kind: :meth:`Problem.apply` writes the edits into the scene (with gradients enabled
on what the renderer reads) and :meth:`Problem.gradient` turns the gradient Dr.Jit computed
for that into :math:`\partial\mathcal{L}/\partial\theta`.

- **Meshes** (:class:`MeshProblem`): the renderer reads two per-vertex attributes (the
  looked-up normal and position, world space) that the host computes (numpy, closest
  points). Dr.Jit gives :math:`g = \partial\mathcal{L}/\partial\,\mathrm{attributes}`; the
  product with :math:`\partial\,\mathrm{attributes}/\partial\theta` is taken by forward
  differences, each on the vertices that the solved edits may reach *and* the loss sees
  (a non-zero :math:`g`): one render per view per step whatever the number of edits.
- **Mitsuba's analytic sphere** (:class:`SphereProblem`): the lookup runs per shading point
  inside the BSDF, so Dr.Jit differentiates it down to the packed edit buffer
  (:mod:`~mi_shadeedit.edits.analytic`); only :math:`\theta \mapsto` buffer is differenced on
  the host (cheap: no render, no lookup).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from ..edits import Edit
from ..errors import ShadeEditError
from .unknowns import Unknown, unknown

#: The share of the gradient's weight (sum of |dL/d attribute| over the points) left out of
#: the finite differences on a mesh: the points that carry least of it.
GRADIENT_TAIL = 2e-3


class Problem:
    """The edits being solved on one shape, on top of its current stack."""

    def __init__(self, session, editable):
        self.session = session
        self.editable = editable
        self.surface = editable.surface
        self.mode = editable.edits.mode
        self.base = list(editable.edits.drags)
        self.unknowns: list[Unknown] = []
        self.theta = np.zeros(0)

    @property
    def count(self) -> int:
        return len(self.unknowns)

    def slices(self) -> list[slice]:
        out, i = [], 0
        for u in self.unknowns:
            out.append(slice(i, i + u.size))
            i += u.size
        return out

    def add(self, edit: Edit) -> None:
        u = unknown(self.surface, edit)
        self.unknowns.append(u)
        self.theta = np.concatenate([self.theta, u.theta0])

    def pop(self) -> None:
        """Remove the newest edit."""
        u = self.unknowns.pop()
        self.theta = self.theta[:len(self.theta) - u.size]

    def edits(self, theta: np.ndarray | None = None) -> list[Edit]:
        theta = self.theta if theta is None else theta
        return [u.make(theta[s]) for u, s in zip(self.unknowns, self.slices(), strict=True)]

    def state(self) -> tuple[list[Edit], np.ndarray]:
        return self.edits(), self.theta.copy()

    def recenter(self) -> None:
        """New charts at the current points (chart coordinates back to 0)."""
        theta = []
        for i, (u, s) in enumerate(zip(self.unknowns, self.slices(), strict=True)):
            self.unknowns[i] = u.recentred(self.theta[s])
            theta.append(self.unknowns[i].theta0)
        self.theta = np.concatenate(theta) if theta else np.zeros(0)

    def clamp(self) -> None:
        for u, s in zip(self.unknowns, self.slices(), strict=True):
            self.theta[s] = u.clamp(self.theta[s])

    def steps(self) -> np.ndarray:
        return np.concatenate([u.steps() for u in self.unknowns])

    def rates(self) -> np.ndarray:
        return np.concatenate([u.rates() for u in self.unknowns])

    # ------------------------------------------------------------ per surface kind
    def apply(self, grad: bool):
        """Write the current edits into the scene; with ``grad``, return the Dr.Jit arrays
        the renderer reads, with gradients enabled."""
        raise NotImplementedError

    def gradient(self, handle) -> np.ndarray:
        """dL/dtheta, after ``dr.backward`` of a loss of renders made after :meth:`apply`."""
        raise NotImplementedError

    def restore(self) -> None:
        """Put the session's own edit data back into the scene."""
        raise NotImplementedError


class MeshProblem(Problem):
    """A mesh: the edits reach the renderer as the looked-up normal and position at its
    vertices (two vertex attributes) and at the samples of its lattices (the material's
    sample table), as the session shows them.

    On a coarse mesh (:data:`VERTICES_PER_PIXEL`) the lattices' layout (which faces, at what
    resolution) is the session's own for the stack being solved, made anew at the start of
    every stage (:meth:`recenter`); within a stage their samples' values follow the edits at
    every step. Without them a coarse mesh
    would be solved as the interpolation of its corners, which is not what it shows (31.9 dB
    apart on the 642-vertex figure).
    """

    #: Lattices are solved where the mesh has fewer vertices than this many per pixel the
    #: object covers in the views (a finer mesh shows its corners' interpolation to within
    #: the render's noise: the paper's 18,721-vertex sphere at 64 x 64, 9 a pixel, 50 dB).
    VERTICES_PER_PIXEL = 4.0

    def __init__(self, session, editable, pixels: float = 0.0):
        super().__init__(session, editable)
        from ..bsdf import LATTICE_SAMPLE

        self.field = editable.field
        self._sample_width = LATTICE_SAMPLE
        params = session.params
        self._own = (mi.Float(params[editable.key_position]),
                     mi.Float(params[editable.key_normal]))
        self._own_flag = mi.Float(params[editable.key_edited])
        self.bsdf = editable.shape.bsdf()
        # Lattices where this mesh has its material's tables to itself.
        shared = [m for m in session.shapes.values() if m is not editable
                  and hasattr(m, "field") and m.shape.bsdf() is self.bsdf]
        coarse = len(editable.field.rest) < self.VERTICES_PER_PIXEL * pixels
        self.lattices = hasattr(self.bsdf, "set_lattices") and not shared and coarse
        self._base_state = self.field.state(self.base, self.mode, exact=True)
        self._at: tuple[bytes, np.ndarray, np.ndarray] | None = None
        self._layout(None)

    # ------------------------------------------------------------ the points read
    def _layout(self, lattice) -> None:
        """The points whose lookup the renderer reads: the vertices, then ``lattice``'s
        samples (its faces in order, each one's samples in the lattice's own order)."""
        from ..edits.lattice import count, lattice_bary
        from ..geometry import SurfacePoints

        rest = self.field.rest
        self.n_vertices = len(rest)
        self.lattice = lattice if lattice is not None and len(lattice) else None
        if self.lattice is None:
            self.points = rest
            samples = None
        else:
            lat = self.lattice
            face = np.concatenate([np.full(count(r), f) for f, r in zip(lat.faces, lat.res,
                                                                         strict=True)])
            bary = np.concatenate([lattice_bary(r) for r in lat.res])
            order = np.concatenate([np.arange(o, o + count(r)) for o, r in
                                    zip(lat.offset, lat.res, strict=True)])
            f2 = np.empty_like(face)
            b2 = np.empty_like(bary)
            f2[order], b2[order] = face, bary
            x = np.einsum("ij,ijk->ik", b2, rest.p[self.editable.faces[f2]])
            if self.surface.can_fold:
                samples = SurfacePoints(x, f2.astype(np.int64), b2)
                self.points = SurfacePoints(np.concatenate([rest.p, x]),
                                            np.concatenate([rest.face, samples.face]),
                                            np.concatenate([rest.bary, samples.bary]))
            else:  # a mesh edited as a sphere: its samples on the sphere, as the field's
                samples = SurfacePoints(self.surface.project(x).p)
                self.points = SurfacePoints(np.concatenate([rest.p, samples.p]))
            from ..lattices import records

            ed = self.editable
            self._records, _ = records(lat, ed._world_positions, ed.faces, ed.to_world,
                                       ed._normal_to_world, 0)
        # What every point shows under the stack below the solved edits.
        bp, bn = self._base_state.p, self._base_state.n
        if samples is not None:
            if self.base and self.surface.can_fold:
                sp, sn = self.field.fold(samples, self._base_state)
            else:
                from ..edits.evaluate import lookup

                at = lookup(self.base, samples, self.surface, self.mode) if self.base \
                    else samples
                sp, sn = at.p.copy(), self.surface.normal(at)
            bp, bn = np.concatenate([bp, sp]), np.concatenate([bn, sn])
        self._base = self._world(bp, bn)
        self._flags = np.ones(len(self.editable.faces), np.float32)
        if self.lattice is not None:
            self._flags[self.lattice.faces] = 2 + np.arange(len(self.lattice))
        self._at = None

    def recenter(self) -> None:
        super().recenter()
        if self.lattices:
            state = self.field.state(self.base + self.edits(), self.mode, exact=True)
            self._layout(state.lattice)

    def reach(self, theta: np.ndarray | None = None, margin: float = 0.02) -> np.ndarray:
        """Indices of the points whose lookup the solved edits may change (a superset).

        An edit with a ``wendland`` kernel moves only points within its radius of its centre;
        in sequential mode a point meets the older edits after the newer ones moved it, by at
        most each one's step bound. ``margin`` (of the surface size) covers the
        finite-difference steps.
        """
        rest = self.points.p
        edits = self.edits(theta)
        if any(e.kernel != "wendland" for e in edits):
            return np.arange(len(rest))
        near = np.zeros(len(rest), bool)
        slack = margin * self.surface.size
        for u, e in reversed(list(zip(self.unknowns, edits, strict=True))):
            centre, radius, moves = u.reach(e)
            d = rest - centre
            near |= np.einsum("ij,ij->i", d, d) < (radius * (1 + 1e-3) + slack) ** 2
            if self.mode == "sequential":
                slack += moves
        return np.flatnonzero(near)

    def _world(self, p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ed = self.editable
        m = ed.to_world
        n_world = n @ ed._normal_to_world
        length = np.linalg.norm(n_world, axis=1, keepdims=True)
        n_world = np.divide(n_world, length, out=np.zeros_like(n_world), where=length > 0)
        return p @ m[:3, :3].T + m[:3, 3], n_world

    def lookup(self, theta: np.ndarray | None, index: np.ndarray):
        """World-space looked-up positions and normals at the points ``index``.

        As the session composes a stack: the solved edits warp each point (newest first),
        and the stack below them is read where they land (its stored lookup, or the surface
        itself); vertices that do not move keep their own normal.
        """
        from ..edits.evaluate import lookup_paper, warp

        rest = self.points.take(index)
        edits = self.edits(theta)
        if self.mode == "paper":
            points = lookup_paper(self.base + edits, rest, self.surface)
        else:
            # A mesh edited as a sphere evaluates the whole stack at each point, as its
            # field does; a mesh reads the stack below where the solved edits land.
            fold = self.surface.can_fold and self.base
            points = rest
            for e in reversed(edits if self.surface.can_fold else self.base + edits):
                points = warp(e, points, self.surface)
        if len(index) == 0:
            p, n = points.p, np.zeros((0, 3))
        elif self.mode != "paper" and fold:
            p, n = self.field.fold(points, self._base_state)
        else:
            p, n = points.p, self.surface.normal(points)
        # Vertices the solved edits leave where they are keep the stack's own values.
        unmoved = (index < self.n_vertices) & np.all(points.p == rest.p, axis=1)
        p, n = p.copy(), n.copy()
        p[unmoved] = self._base_state.p[index[unmoved]]
        n[unmoved] = self._base_state.n[index[unmoved]]
        return self._world(p, n)

    def attributes(self, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World-space looked-up positions and normals (float64) at every point read (the
        vertices, then the lattice samples) at ``theta``."""
        theta = self.theta if theta is None else theta
        p, n = (a.copy() for a in self._base)
        index = self.reach(theta, margin=0.0)
        p[index], n[index] = self.lookup(theta, index)
        # Kept for the gradient: its unperturbed rows (no second lookup).
        self._at = (theta.tobytes(), p, n)
        return p, n

    def apply(self, grad: bool):
        ed = self.editable
        p_all, n_all = self.attributes()
        v = self.n_vertices
        p = mi.Float(p_all[:v].astype(np.float32).ravel())
        n = mi.Float(n_all[:v].astype(np.float32).ravel())
        samples = None
        if self.lattice is not None:
            self.bsdf.set_lattices(self._records, np.concatenate([n_all[v:], p_all[v:]], 1))
            samples = self.bsdf._samples
        if grad:
            dr.enable_grad(p, n)
            if samples is not None:
                dr.enable_grad(samples)
        params = self.session.params
        params[ed.key_position] = p
        params[ed.key_normal] = n
        params[ed.key_edited] = mi.Float(self._flags)
        params.update()
        return p, n, samples

    def gradient(self, handle) -> np.ndarray:
        p, n, samples = handle
        g_p = np.array(dr.grad(p), np.float64).reshape(-1, 3)
        g_n = np.array(dr.grad(n), np.float64).reshape(-1, 3)
        if samples is not None:
            count = len(self.points) - self.n_vertices
            g = np.array(dr.grad(samples), np.float64).reshape(-1, self._sample_width)[:count]
            g_n = np.concatenate([g_n, g[:, 0:3]])
            g_p = np.concatenate([g_p, g[:, 3:6]])
        return self.chain(g_p, g_n)

    def restore(self) -> None:
        params = self.session.params
        params[self.editable.key_position], params[self.editable.key_normal] = self._own
        params[self.editable.key_edited] = self._own_flag
        if self.lattices:
            self.editable.lattice_changed = True
            self.session._write_lattices()
        params.update()

    def chain(self, g_p: np.ndarray, g_n: np.ndarray, central: bool = False) -> np.ndarray:
        """dL/dtheta from dL/d(positions) and dL/d(normals) ``(N, 3)`` at the points read:
        finite differences.

        Only the points that both an edit may reach and the loss sees (a non-zero gradient)
        are re-evaluated; forward differences (one host evaluation per parameter) or central
        ones (two).
        """
        weight = np.abs(g_p).sum(axis=1) + np.abs(g_n).sum(axis=1)
        rows = np.intersect1d(self.reach(), np.flatnonzero(weight > 0))
        grad = np.zeros_like(self.theta)
        if not len(rows):
            return grad
        # The rows that carry all but GRADIENT_TAIL of the gradient's weight: the blurred
        # loss spreads a little of it over every point it sees.
        order = rows[np.argsort(weight[rows])[::-1]]
        mass = np.cumsum(weight[order])
        rows = np.sort(order[:int(np.searchsorted(mass, (1 - GRADIENT_TAIL) * mass[-1])) + 1])
        g_p, g_n = g_p[rows], g_n[rows]
        p0, n0 = self._unperturbed(rows)
        for j, h in enumerate(self.steps()):
            grad[j] = self._derivative(j, h, rows, p0, n0, g_p, g_n, central)
        return grad

    def _derivative(self, j, h, rows, p0, n0, g_p, g_n, central) -> float:
        """One parameter's derivative of the loss; a backward difference where the forward
        step leaves the surface's reach (an edit whose points are on two parts), 0 where
        both do."""
        def at(step):
            theta = self.theta.copy()
            theta[j] += step
            try:
                return self.lookup(theta, rows)
            except ShadeEditError:
                return None

        plus = at(h)
        minus = at(-h) if central or plus is None else None
        if plus is not None and minus is not None:
            (p1, n1), (p0, n0), step = plus, minus, 2 * h
        elif plus is not None:
            (p1, n1), step = plus, h
        elif minus is not None:
            (p1, n1), step = (p0, n0), h
            p0, n0 = minus
        else:
            return 0.0
        return float(np.sum(g_p * (p1 - p0)) + np.sum(g_n * (n1 - n0))) / step

    def _unperturbed(self, rows: np.ndarray):
        """The lookup at ``theta`` on ``rows``: :meth:`attributes`' (every point outside its
        reach keeps the stack's own value there, bit for bit), else evaluated."""
        if self._at is not None and self._at[0] == self.theta.tobytes():
            _, p, n = self._at
            return p[rows], n[rows]
        return self.lookup(self.theta, rows)


class SphereProblem(Problem):
    """Mitsuba's analytic sphere: the edits reach the BSDF as one packed Dr.Jit buffer.

    Reverse-mode gradients reach the buffer only with Dr.Jit's loops, conditionals and calls
    in evaluated mode (:data:`EVALUATED`; the solver sets that) and with a correlated render.
    """

    def apply(self, grad: bool):
        from ..edits.analytic import pack

        lookup = self.editable.lookup
        edits = self.base + self.edits()
        lookup.set_edits(edits, self.mode)
        if not grad:
            return None
        buf = mi.Float(pack(edits, self.surface))
        dr.enable_grad(buf)
        lookup._packed = buf
        return buf

    def _records(self, theta: np.ndarray) -> np.ndarray:
        """The solved edits' packed records ``(count, STRIDE)`` in float64."""
        from ..edits.analytic import _OFFSETS, STRIDE, record

        edits = self.edits(theta)
        out = np.zeros((len(edits), STRIDE))
        for i, e in enumerate(edits):
            for name, value in record(e, self.surface).items():
                offset, _, n = _OFFSETS[name]
                out[i, offset:offset + n] = value
        return out

    def gradient(self, handle) -> np.ndarray:
        from ..edits.analytic import STRIDE

        g = np.array(dr.grad(handle), np.float64)
        first = len(self.base) * STRIDE
        g = g[first:first + self.count * STRIDE].reshape(self.count, STRIDE)
        r0 = self._records(self.theta)
        grad = np.zeros_like(self.theta)
        for j, h in enumerate(self.steps()):
            plus = self.theta.copy()
            plus[j] += h
            grad[j] = float(np.sum(g * (self._records(plus) - r0))) / h
        return grad

    def restore(self) -> None:
        self.editable.apply(self.session.params)


#: Dr.Jit's symbolic modes turned off while solving on an analytic shape.
EVALUATED = (dr.JitFlag.SymbolicLoops, dr.JitFlag.SymbolicConditionals,
             dr.JitFlag.SymbolicCalls)


def problem(session, editable, pixels: float = 0.0) -> Problem:
    """The :class:`Problem` for ``editable``'s surface kind; ``pixels``: how many the object
    covers in the views (on a mesh: whether its lattices are solved)."""
    if hasattr(editable, "field"):
        return MeshProblem(session, editable, pixels)
    return SphereProblem(session, editable)
