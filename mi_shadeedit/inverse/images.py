"""Image tools of the inverse edit: blur, the object's coverage of each pixel, PSNR, masks."""

from __future__ import annotations

import functools
import math

import mitsuba as mi
import numpy as np

from ..errors import ShadeEditError


@functools.lru_cache(maxsize=32)
def _blur_matrix(n: int, sigma: float) -> np.ndarray:
    """``(n, n)`` symmetric matrix of a 1D Gaussian blur with zero padding: the kernel
    truncated at 3 sigma and normalised to sum 1 (scipy's ``gaussian_filter`` with
    ``mode="constant", truncate=3.0``)."""
    radius = int(3.0 * sigma + 0.5)
    k = np.arange(-radius, radius + 1)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    w /= w.sum()
    offset = np.arange(n)[None, :] - np.arange(n)[:, None]
    g = np.where(np.abs(offset) <= radius, w[np.clip(offset + radius, 0, 2 * radius)], 0.0)
    g.flags.writeable = False
    return g


def blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur over the first two axes with zero padding (a self-adjoint operator:
    the same symmetric matrix on each side)."""
    if sigma <= 0:
        return image
    image = np.asarray(image, np.float64)
    gy = _blur_matrix(image.shape[0], float(sigma))
    gx = _blur_matrix(image.shape[1], float(sigma))
    if image.ndim == 2:
        return gy @ image @ gx
    return np.einsum("ij,jk...,kl->il...", gy, image, gx, optimize=True)


def coverage(session, sensor: mi.Sensor | None = None, shape: str | None = None,
             samples: int = 4) -> np.ndarray:
    """The fraction of each pixel that the shape covers, ``(H, W)`` in [0, 1].

    ``samples`` x ``samples`` rays per pixel, on a regular grid.
    """
    if not hasattr(session, "editable"):
        raise ShadeEditError(f"coverage needs a Session, got {type(session).__name__}")
    editable = session.editable(shape)
    sensor = sensor or session.sensor
    w, h = (int(v) for v in sensor.film().crop_size())
    n = int(samples)
    iy, ix, sy, sx = np.meshgrid(np.arange(h), np.arange(w), np.arange(n), np.arange(n),
                                 indexing="ij")
    px = ((ix + (sx + 0.5) / n) / w).ravel().astype(np.float32)
    py = ((iy + (sy + 0.5) / n) / h).ravel().astype(np.float32)
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(px, py), mi.Point2f(0.5))
    si = session.scene.ray_intersect(ray)
    hit = si.is_valid() & (si.shape == mi.ShapePtr(editable.shape))
    return np.array(hit, bool).reshape(h, w, n * n).mean(axis=2)


def psnr(image: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None,
         peak: float | None = None) -> float:
    """Peak signal-to-noise ratio (dB) of ``image`` against ``reference`` on ``mask``.

    ``peak`` defaults to the reference's largest value on the mask.
    """
    a, b = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    if a.shape != b.shape or a.ndim not in (2, 3):
        raise ShadeEditError(f"psnr needs two images of one shape, got {a.shape} and {b.shape}")
    m = np.ones(a.shape[:2], bool) if mask is None else np.asarray(mask, bool)
    if m.shape != a.shape[:2]:
        raise ShadeEditError(f"psnr mask must be {a.shape[:2]}, got {m.shape}")
    if not m.any():
        raise ShadeEditError("psnr mask selects no pixel")
    if peak is None:
        peak = float(b[m].max())
    mse = float(np.mean((a[m] - b[m]) ** 2))
    if mse == 0:
        return math.inf
    # A black reference (peak 0) matched by anything else: infinitely far, not an error.
    return 10 * math.log10(peak**2 / mse) if peak != 0 else -math.inf


def highlight(image: np.ndarray, base: np.ndarray, mask: np.ndarray | None = None,
              level: float = 0.5) -> np.ndarray:
    """Where ``image`` rises above ``base`` by at least ``level`` of its largest rise.

    The highlight of a render as a boolean ``(H, W)`` mask: with ``base`` the same object
    without its specular part (or an unedited render), ``level=0.5`` is the region at half
    maximum.
    """
    image, base = np.asarray(image, np.float64), np.asarray(base, np.float64)
    if image.shape != base.shape:
        raise ShadeEditError(
            f"highlight needs an image and a base of one shape, got {image.shape} and"
            f" {base.shape}")
    rise = image - base
    rise = rise.mean(axis=2) if rise.ndim == 3 else rise
    if mask is not None:
        rise = np.where(mask, rise, 0)
    top = float(rise.max())
    return rise >= level * top if top > 0 else np.zeros(rise.shape, bool)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1 where both are empty)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape:
        raise ShadeEditError(f"iou needs two masks of one shape, got {a.shape} and {b.shape}")
    union = int((a | b).sum())
    return 1.0 if union == 0 else int((a & b).sum()) / union
