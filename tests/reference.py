"""Independent numpy references: the edit maths of DESIGN §2 and equation (3) of the paper.

Nothing here imports mi_shadeedit: it is written from the formulas, in float64.
"""

from __future__ import annotations

import numpy as np


def wendland(d, r):
    t = d / r
    return np.where(t < 1, (1 - t) ** 4 * (1 + 4 * t), 0.0)


def inverse(d, r):
    return np.where(d > r, r / np.maximum(d, 1e-300), 1.0)


KERNELS = {"wendland": wendland, "inverse": inverse}


def project_sphere(y, x, c=(0, 0, 0), r=1.0):
    """proj(Y) = c + r (Y - c) / |Y - c|, X where Y = c."""
    c = np.asarray(c, float)
    d = y - c
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.where(n > 0, c + r * d / np.where(n > 0, n, 1), x)


def warp(x, drag, c=(0, 0, 0), r=1.0):
    a, b = np.asarray(drag["source"], float), np.asarray(drag["target"], float)
    w = KERNELS[drag.get("kernel", "wendland")](np.linalg.norm(x - b, axis=-1), drag["radius"])
    step = w[:, None] * (a - b)
    moved = np.any(step != 0, axis=1, keepdims=True)
    return np.where(moved, project_sphere(x + step, x, c, r), x)


def lookup_sequential(x, drags, c=(0, 0, 0), r=1.0):
    """L = W_1 o ... o W_n (the newest drag acts first)."""
    x = np.asarray(x, float)
    for drag in reversed(drags):
        x = warp(x, drag, c, r)
    return x


def lookup_paper(x, drags, c=(0, 0, 0), r=1.0):
    """L(X) = proj(X + sum_k w_k(|X - B_k|) (A_k - B_k))."""
    x = np.asarray(x, float)
    s = np.zeros_like(x)
    for drag in drags:
        a, b = np.asarray(drag["source"], float), np.asarray(drag["target"], float)
        w = KERNELS[drag.get("kernel", "wendland")](np.linalg.norm(x - b, axis=-1), drag["radius"])
        s += w[:, None] * (a - b)
    return np.where(np.any(s != 0, axis=1, keepdims=True), project_sphere(x + s, x, c, r), x)


def intersect_sphere(o, d, c=(0, 0, 0), r=1.0):
    """Nearest hit t of rays o + t d (d unit) with the sphere; NaN for a miss."""
    oc = o - np.asarray(c, float)
    b = np.sum(oc * d, -1)
    disc = b * b - (np.sum(oc * oc, -1) - r * r)
    return np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0)), np.nan)


def phong_lambert(n, v, l, kd, ks, exponent, normalization="paper", n_true=None,  # noqa: E741
                  v_true=None):
    """Equation (3) per point: I = kd cos(alpha) + ks cos^n(gamma) (for unit irradiance).

    n: shading normal, v: towards the viewer, l: towards the light, all unit (N, 3).
    ``energy``: (kd / pi + ks (n + 2) / (2 pi) cos^n(gamma)) cos(alpha).
    ``n_true``: the true surface normal (zero where the light or viewer is below it);
    ``v_true``: the true direction to the viewer, for that test (default ``v``).
    """
    cos_alpha = np.sum(n * l, -1)
    r = 2 * cos_alpha[:, None] * n - l
    cos_gamma = np.maximum(np.sum(r * v, -1), 0)
    lit = cos_alpha > 0
    cos_alpha = np.maximum(cos_alpha, 0)
    spec = np.where(lit, cos_gamma**exponent, 0)
    if normalization == "paper":
        value = kd * cos_alpha + ks * spec
    else:
        value = (kd / np.pi + ks * (exponent + 2) / (2 * np.pi) * spec) * cos_alpha
    if n_true is not None:
        v_true = v if v_true is None else v_true
        ok = (np.sum(n_true * l, -1) > 0) & (np.sum(n_true * v_true, -1) > 0)
        value = np.where(ok, value, 0)
    return value


# --------------------------------------------------------------------------- meshes
# Closest points come from libigl (the product uses fcpw): an independent computation.
def closest_on_mesh(y, V, F):
    """Closest points of the mesh (V, F) to y: (points, triangle index, barycentrics)."""
    import igl

    y = np.ascontiguousarray(y, dtype=np.float64)
    _, tri, c = igl.point_mesh_squared_distance(y, np.ascontiguousarray(V, np.float64),
                                                np.ascontiguousarray(F, np.int64))
    return c, tri, barycentric(c, *(V[F[tri, k]] for k in range(3)))


def barycentric(p, a, b, c):
    """Barycentric coordinates of points p in triangles (a, b, c), by areas (p on the plane)."""
    v0, v1, v2 = b - a, c - a, p - a
    d00, d01, d11 = (v0 * v0).sum(-1), (v0 * v1).sum(-1), (v1 * v1).sum(-1)
    d20, d21 = (v2 * v0).sum(-1), (v2 * v1).sum(-1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1 - v - w, v, w], -1)


def mesh_normal(N, F, tri, bary):
    n = (bary[..., None] * N[F[tri]]).sum(1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


# ----------------------------------------------------------- highlight operators (issue 8)
# Each operator about a centre C with unit normal n there: r = X - C, h = n . r, q = r - h n,
# T(X) = C + h n + M(q), and the warp W(X) = proj(X + w(d(X, C)) (T(X) - X)).
def tangent_axes(n, direction):
    """e1 = the direction projected onto the plane normal to n, normalised; e2 = n x e1."""
    d = np.asarray(direction, float)
    t = d - np.dot(d, n) * n
    e1 = t / np.linalg.norm(t)
    return e1, np.cross(n, e1)


def rotation_about(n, angle):
    """The 3x3 matrix turning vectors by ``angle`` (radians) about the unit axis n."""
    k = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def operator_target(x, op, n):
    """T(X) of an operator (its file dictionary) for (N, 3) points, n the unit normal at C."""
    c = np.asarray(op["center"], float)
    r = x - c
    h = r @ n
    q = r - h[:, None] * n
    kind = op["type"]
    if kind == "scale":
        m = q / op["factor"]
    elif kind == "rotate":  # backward: the offset turned by -angle
        m = q @ rotation_about(n, -np.radians(op["angle"])).T
    elif kind == "split":
        e1, _ = tangent_axes(n, op["direction"])
        m = q - 0.5 * op["separation"] * np.sign(q @ e1)[:, None] * e1
    elif kind == "square":
        e1, e2 = tangent_axes(n, op["direction"])
        a, b = q @ e1, q @ e2
        l2 = np.hypot(a, b)
        ratio = np.where(l2 > 0, np.maximum(np.abs(a), np.abs(b)) / np.where(l2 > 0, l2, 1), 1)
        m = (1 + op.get("strength", 1.0) * (ratio - 1))[:, None] * q
    else:
        raise ValueError(kind)
    return c + h[:, None] * n + m


def edit_move(x, edit, normal_at):
    """w(d(X, C)) times the edit's move: A - B for a drag, T(X) - X for an operator.

    ``normal_at(p)``: the unit surface normal at the surface point p (for operators).
    """
    kernel = KERNELS[edit.get("kernel", "wendland")]
    if edit["type"] == "drag":
        a, b = np.asarray(edit["source"], float), np.asarray(edit["target"], float)
        return kernel(np.linalg.norm(x - b, axis=-1), edit["radius"])[:, None] * (a - b)
    c = np.asarray(edit["center"], float)
    w = kernel(np.linalg.norm(x - c, axis=-1), edit["radius"])
    return w[:, None] * (operator_target(x, edit, normal_at(c)) - x)


def lookup_edits(x, edits, project, normal_at, mode="sequential"):
    """L(X) for a stack of drags and operators (file dictionaries, oldest first).

    ``project(y)``: the nearest surface points of (N, 3) points; ``normal_at``: as for
    :func:`edit_move`. Sequential: newest first, each move projected; paper: the sum of all
    moves, projected once. X itself wherever the move is zero.
    """
    x = np.asarray(x, float).copy()
    if mode == "paper":
        s = sum((edit_move(x, e, normal_at) for e in edits), np.zeros_like(x))
        moved = np.any(s != 0, axis=1)
        x[moved] = project(x[moved] + s[moved])
        return x
    for e in reversed(edits):
        s = edit_move(x, e, normal_at)
        moved = np.any(s != 0, axis=1)
        if moved.any():
            x[moved] = project(x[moved] + s[moved])
    return x


def sphere_surface(c=(0, 0, 0), r=1.0):
    """(project, normal_at) of a sphere."""
    c = np.asarray(c, float)
    return (lambda y: project_sphere(y, y, c, r),
            lambda p: (p - c) / np.linalg.norm(p - c))
