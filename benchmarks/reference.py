"""A vectorised numpy reference of the edit maths, the baseline of the edit benchmark.

The same maths as :func:`mi_shadeedit.edits.lookup_sequential` with the wendland kernel on a
sphere, written the way a careful numpy user would: float32 per-component arrays (an
``(V, 3)`` array is several times slower), in-place ufuncs, and blocks of points small enough
for the temporaries to stay in cache. Every drag still visits every point, as in the Dr.Jit
code.
"""

from __future__ import annotations

import numpy as np

from mi_shadeedit import Drag

#: Points per block: ~10 float32 temporaries of this size fit in a core's L2 cache.
BLOCK = 32_768


def lookup_numpy(
    points: np.ndarray,
    drags: list[Drag],
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    radius: float = 1.0,
    block: int = BLOCK,
) -> np.ndarray:
    r"""Sequential composition :math:`L = W_1 \circ \dots \circ W_n` (newest drag first).

    Parameters
    ----------
    points
        ``(3, V)`` float32 points on the sphere.
    drags
        Wendland drags, oldest first.
    center, radius
        The sphere that ``proj`` projects onto.
    block
        Points processed together (the result does not depend on it).

    Returns
    -------
    np.ndarray
        ``(3, V)`` float32 lookup points.
    """
    if any(g.kernel != "wendland" for g in drags):
        raise ValueError("the numpy reference implements the wendland kernel only")
    f = np.float32
    params = [
        (np.array(g.target, f), np.array(g.source, f) - np.array(g.target, f), f(g.radius))
        for g in reversed(drags)
    ]
    c = np.array(center, f)
    out = np.array(points, dtype=f, copy=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        for start in range(0, out.shape[1], block):
            _block(out[:, start : start + block], params, c, f(radius))
    return out


def _norm(v: np.ndarray, out: np.ndarray, tmp: np.ndarray) -> None:
    """out = |v| for a (3, n) block, in place (tmp: scratch of n)."""
    np.multiply(v[0], v[0], out=out)
    for i in (1, 2):
        np.multiply(v[i], v[i], out=tmp)
        out += tmp
    np.sqrt(out, out=out)


def _block(p: np.ndarray, params, c: np.ndarray, sphere_radius: np.float32) -> None:
    """Apply all drags (newest first) to the ``(3, n)`` block ``p`` in place."""
    f = np.float32
    n = p.shape[1]
    d = np.empty((3, n), f)
    t, s, w, tmp = (np.empty(n, f) for _ in range(4))
    moved, nonzero = np.empty(n, bool), np.empty(n, bool)
    for b, move, r in params:
        # t = |P - B| / r
        np.subtract(p, b[:, None], out=d)
        _norm(d, t, tmp)
        t /= r
        # w = (1 - t)^4 (1 + 4 t) where t < 1, else 0
        np.subtract(f(1), t, out=s)
        np.multiply(s, s, out=s)
        np.multiply(s, s, out=s)
        np.multiply(t, f(4), out=w)
        w += f(1)
        w *= s
        np.less(t, f(1), out=moved)
        w *= moved
        # Y = P + step - c with step = w (A - B); where step = 0, P stays exactly as it is
        np.multiply(w, move[:, None], out=d)
        np.not_equal(d[0], f(0), out=moved)
        for i in (1, 2):
            np.not_equal(d[i], f(0), out=nonzero)
            moved |= nonzero
        d += p
        d -= c[:, None]
        # proj(Y) = c + R Y / |Y| (|Y| = 0 has no nearest point: P stays)
        _norm(d, t, tmp)
        np.greater(t, f(0), out=nonzero)
        moved &= nonzero
        np.divide(sphere_radius, t, out=t)
        d *= t
        d += c[:, None]
        np.copyto(p, d, where=moved)
