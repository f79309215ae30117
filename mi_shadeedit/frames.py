"""Frames for the screen: film values to 8-bit sRGB RGBA pixels, in one Dr.Jit kernel.

A frame's pixels are packed four bytes to a 32-bit lane (R, G, B, A = 255 in memory order),
so the bytes come back from Dr.Jit as an ``(H, W, 4)`` array with no numpy pass over them, in
the layout a page's canvas takes.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np


def opaque(value: float) -> mi.Float:
    """``value`` as an opaque Dr.Jit Float: a new value does not compile a new kernel."""
    return dr.opaque(mi.Float, float(value))


def srgb_byte(x: mi.Float) -> mi.UInt32:
    """Linear values, clamped to [0, 1], with the sRGB curve, rounded to the nearest byte."""
    x = dr.clip(x, 0.0, 1.0)
    y = dr.select(x <= 0.0031308, x * 12.92, 1.055 * dr.power(x, 1.0 / 2.4) - 0.055)
    return mi.UInt32(y * 255.0 + 0.5)


def pack(rgb: mi.Color3f) -> mi.UInt32:
    """sRGB bytes of linear ``rgb``, one opaque RGBA pixel per lane (little-endian)."""
    return (srgb_byte(rgb.x) | (srgb_byte(rgb.y) << 8) | (srgb_byte(rgb.z) << 16)
            | mi.UInt32(0xFF000000))


def background_color(background) -> mi.Color3f:
    """A linear colour (a number or three) as opaque Dr.Jit values: another colour, the
    same kernel."""
    values = np.broadcast_to(np.asarray(background, np.float64).ravel(), (3,))
    return mi.Color3f(*(opaque(v) for v in values))


def composite(film: mi.Float, pixel: mi.UInt32, scale, background,
              channels: int = 4) -> mi.Color3f:
    """Pixels ``pixel`` of flat ``film`` values (RGB, or premultiplied RGB and coverage),
    times ``scale``, over the linear colour ``background`` where the coverage is short of 1."""
    background = background_color(background)
    base = pixel * channels
    rgb = mi.Color3f(*(dr.gather(mi.Float, film, base + c) for c in range(3))) * scale
    if channels == 4:
        rgb += (1.0 - dr.gather(mi.Float, film, base + 3) * scale) * background
    return rgb


def to_numpy(packed: mi.UInt32, resolution) -> np.ndarray:
    """Packed pixels as ``(H, W, 4)`` ``uint8`` (evaluates them)."""
    w, h = resolution
    return np.array(packed).view(np.uint8).reshape(h, w, 4)


def srgb_frame(film_sum, spp: int, resolution, background) -> np.ndarray:
    """sRGB RGBA bytes ``(H, W, 4)`` of a sum of ``spp`` samples per pixel of film values.

    ``film_sum`` is the flat Dr.Jit Float of an ``(H, W, 4)`` film (premultiplied RGB and
    coverage), ``background`` a linear colour (one value or three): each channel is
    ``rgb + (1 - alpha) * back`` (as :meth:`Session.render` composites it), clamped to [0, 1],
    encoded with the sRGB curve and rounded to the nearest byte; alpha is 255.
    """
    w, h = resolution
    pixel = dr.arange(mi.UInt32, w * h)
    rgb = composite(film_sum, pixel, opaque(1.0 / spp), background)
    return to_numpy(pack(rgb), resolution)
