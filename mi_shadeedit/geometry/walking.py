"""Walking along a mesh in a chart, in one Dr.Jit kernel (the CPU backend, float64).

The same steps as :func:`.chart.walk_numpy`, which is the readable reference: in the current
face, the target's barycentrics; if they are all >= 0 the walk ends there, else it leaves
through the edge the straight segment meets first and enters the neighbour across it
(``MeshTopology.neighbor``), carrying the point's two edge weights over. A symbolic
``dr.while_loop`` runs every point's walk in one kernel, compiled once for any mesh, chart and
number of points (no value is baked into it): about 1.5 microseconds a face crossed per point
on two cores, against 40 in numpy, whose passes each cost a few dozen small array operations.
"""

from __future__ import annotations

import numpy as np

from ..buffers import aligned
from .chart import INSIDE_EPS, MAX_STEPS, MeshChart, walk_numpy

_AVAILABLE: bool | None = None

# Dr.Jit reads numpy arrays in place and writes each input's alignment into the kernel: the
# same walk compiled anew whenever numpy placed an input differently (60 ms each).


def available() -> bool:
    """Whether Dr.Jit's CPU backend runs here (else walks use numpy)."""
    global _AVAILABLE
    if _AVAILABLE is None:
        try:
            import drjit as dr

            _AVAILABLE = bool(dr.has_backend(dr.JitBackend.LLVM))
        except Exception:  # pragma: no cover - drjit always imports with mitsuba
            _AVAILABLE = False
    return _AVAILABLE


class _MeshArrays:
    """The topology's neighbours in Dr.Jit, and a face -> chart-face scratch array."""

    def __init__(self, topology):
        from drjit.llvm import Int32

        n_f = len(topology.faces)
        neighbor = topology.neighbor.ravel()
        # Per half-edge: the neighbour's face, and its corner k_g + 4 * consistent.
        self.face = Int32(aligned(np.where(neighbor >= 0, neighbor // 3, -1).astype(np.int32)))
        code = np.where(neighbor >= 0, neighbor % 3, 0) + 4 * topology.consistent.ravel()
        self.code = Int32(aligned(code.astype(np.int32)))
        self.local = Int32(aligned(np.full(n_f, -1, np.int32)))


def _arrays(topology) -> _MeshArrays:
    arrays = getattr(topology, "_walk_arrays", None)
    if arrays is None:
        arrays = topology._walk_arrays = _MeshArrays(topology)
    return arrays


def walk(chart: MeshChart, face: np.ndarray, bary: np.ndarray, target: np.ndarray):
    """:meth:`MeshChart.walk`: Dr.Jit where available, else numpy."""
    if not available():
        f, b, _ = walk_numpy(chart, face, bary, target)
        return f, b
    f, b, _ = walk_dr(chart, face, bary, target)
    return f, b


def walk_dr(chart: MeshChart, face: np.ndarray, bary: np.ndarray, target: np.ndarray):
    """The walk in Dr.Jit; returns faces, barycentrics and faces crossed (as numpy)."""
    import drjit as dr
    from drjit.llvm import Bool, Float64, Int32

    arrays = _arrays(chart.topology)
    data = getattr(chart, "_walk_dr", None)
    if data is None:
        c0, inv = chart.walk_data(keep=False)  # Dr.Jit's copies below are the ones kept
        data = chart._walk_dr = (
            Int32(aligned(chart.faces.astype(np.int32))),
            Int32(aligned(np.arange(len(chart.faces), dtype=np.int32))),
            Float64(aligned(c0[:, 0])), Float64(aligned(c0[:, 1])),
            [Float64(aligned(inv[:, i, j])) for i in (0, 1) for j in (0, 1)])
    ids, order, c0x, c0y, m = data
    dr.scatter(arrays.local, order, ids)
    dr.eval(arrays.local)  # its own kernel: the walk's must not depend on this chart's size
    try:
        tx, ty = Float64(aligned(target[:, 0])), Float64(aligned(target[:, 1]))
        local, nb_face, nb_code = arrays.local, arrays.face, arrays.code
        f = Int32(aligned(face.astype(np.int32)))
        b0, b1, b2 = (Float64(aligned(bary[:, k])) for k in range(3))
        n = len(face)
        active = dr.full(Bool, True, n)
        steps = dr.zeros(Int32, n)
        limit = dr.opaque(Int32, MAX_STEPS)
        eps = dr.opaque(Float64, INSIDE_EPS)

        def cond(f, b0, b1, b2, active, steps):
            return active & (steps < limit)

        def body(f, b0, b1, b2, active, steps):
            lf = dr.gather(Int32, local, f)
            inside = lf >= 0
            lf = dr.maximum(lf, 0)
            rx = tx - dr.gather(Float64, c0x, lf)
            ry = ty - dr.gather(Float64, c0y, lf)
            e1 = dr.gather(Float64, m[0], lf) * rx + dr.gather(Float64, m[1], lf) * ry
            e2 = dr.gather(Float64, m[2], lf) * rx + dr.gather(Float64, m[3], lf) * ry
            e0 = 1 - e1 - e2
            done = ((e0 >= -eps) & (e1 >= -eps) & (e2 >= -eps)) | ~inside
            # Where the segment from b to e leaves the face: the first barycentric to hit 0.
            s0 = dr.select(e0 < 0, b0 / (b0 - e0), dr.inf)
            s1 = dr.select(e1 < 0, b1 / (b1 - e1), dr.inf)
            s2 = dr.select(e2 < 0, b2 / (b2 - e2), dr.inf)
            k = dr.select((s0 <= s1) & (s0 <= s2), Int32(0), dr.select(s1 <= s2, Int32(1),
                                                                       Int32(2)))
            s = dr.minimum(dr.minimum(s0, s1), s2)
            x0 = dr.maximum(dr.select(k == 0, 0.0, b0 + s * (e0 - b0)), 0.0)
            x1 = dr.maximum(dr.select(k == 1, 0.0, b1 + s * (e1 - b1)), 0.0)
            x2 = dr.maximum(dr.select(k == 2, 0.0, b2 + s * (e2 - b2)), 0.0)
            xs = x0 + x1 + x2
            x0, x1, x2 = x0 / xs, x1 / xs, x2 / xs
            half = 3 * f + k
            g = dr.gather(Int32, nb_face, half, ~done)
            code = dr.gather(Int32, nb_code, half, ~done)
            stop = ~done & (g < 0)
            kg = code & 3
            same = (code >> 2) != 0
            # Our corners k+1 and k+2 become the neighbour's kg+2 and kg+1 (kg+1 and kg+2
            # when the two faces disagree in orientation).
            wa = dr.select(k == 0, x1, dr.select(k == 1, x2, x0))
            wb = dr.select(k == 0, x2, dr.select(k == 1, x0, x1))
            ia = dr.select(same, (kg + 2) % 3, (kg + 1) % 3)
            ib = dr.select(same, (kg + 1) % 3, (kg + 2) % 3)
            n0 = dr.select(ia == 0, wa, dr.select(ib == 0, wb, 0.0))
            n1 = dr.select(ia == 1, wa, dr.select(ib == 1, wb, 0.0))
            n2 = dr.select(ia == 2, wa, dr.select(ib == 2, wb, 0.0))
            c0_, c1_, c2_ = dr.maximum(e0, 0.0), dr.maximum(e1, 0.0), dr.maximum(e2, 0.0)
            cs = c0_ + c1_ + c2_
            fin = done & inside
            move = ~done & ~stop
            b0 = dr.select(fin, c0_ / cs, dr.select(stop, x0, dr.select(move, n0, b0)))
            b1 = dr.select(fin, c1_ / cs, dr.select(stop, x1, dr.select(move, n1, b1)))
            b2 = dr.select(fin, c2_ / cs, dr.select(stop, x2, dr.select(move, n2, b2)))
            f = dr.select(move, g, f)
            steps = dr.select(move, steps + 1, steps)
            return f, b0, b1, b2, move, steps

        f, b0, b1, b2, active, steps = dr.while_loop(
            (f, b0, b1, b2, active, steps), cond, body, label="shadeedit_walk")
        dr.eval(f, b0, b1, b2, steps)
        out_f = np.array(f, np.int64)
        out_b = np.stack([np.array(b0), np.array(b1), np.array(b2)], 1)
        out_s = np.array(steps, np.int64)
    finally:
        dr.scatter(arrays.local, Int32(-1), ids)
        dr.eval(arrays.local)
    return out_f, out_b, out_s
