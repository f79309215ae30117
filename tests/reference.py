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


def phong_lambert(n, v, l, kd, ks, exponent, normalization="paper", n_true=None):  # noqa: E741
    """Equation (3) per point: I = kd cos(alpha) + ks cos^n(gamma) (for unit irradiance).

    n: shading normal, v: towards the viewer, l: towards the light, all unit (N, 3).
    ``energy``: (kd / pi + ks (n + 2) / (2 pi) cos^n(gamma)) cos(alpha).
    ``n_true``: the true surface normal (zero where the light or viewer is below it).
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
        ok = (np.sum(n_true * l, -1) > 0) & (np.sum(n_true * v, -1) > 0)
        value = np.where(ok, value, 0)
    return value
