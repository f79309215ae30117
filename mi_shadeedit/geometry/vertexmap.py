"""The vertex map: a grid over (u, v) of unit normals and positions, sampled bilinearly."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import ShadeEditError
from ..variant import ensure_variant
from .surface import Surface


class VertexMap:
    """Grid of ``(H + 1) x (W + 1)`` nodes at ``u = i / W``, ``v = j / H`` (both ends included).

    Nodes sit on the grid lines, so the seam (u = 0 and u = 1) and the poles (v = 0, 1) are
    sampled exactly and no wrap mode is needed: texture coordinates are remapped to texel
    centres and the texture clamps.

    Parameters
    ----------
    surface
        The surface whose normals and positions fill the map.
    resolution
        ``(W, H)``: the number of cells along u and v.
    """

    def __init__(self, surface: Surface, resolution: tuple[int, int] = (512, 256)):
        ensure_variant()
        W, H = (int(x) for x in resolution)
        if W < 2 or H < 2:
            raise ShadeEditError(f"vertex map resolution must be at least 2x2, got {W}x{H}")
        self.surface = surface
        self.resolution = (W, H)
        u, v = np.meshgrid(np.arange(W + 1) / W, np.arange(H + 1) / H)
        uv = mi.Point2f(u.ravel().astype(np.float32), v.ravel().astype(np.float32))
        n = surface.normal_from_uv(uv)
        p = surface.from_uv(uv)
        shape = (H + 1, W + 1, 3)
        self.normals = np.array(n, dtype=np.float32).T.reshape(shape)
        self.positions = np.array(p, dtype=np.float32).T.reshape(shape)
        self._normal_tex = mi.Texture2f(mi.TensorXf(self.normals))
        self._position_tex = mi.Texture2f(mi.TensorXf(self.positions))

    def _texcoords(self, uv: mi.Point2f) -> mi.Point2f:
        # Node (i, j) is texel (i, j), whose centre is at (i + 1/2) / (W + 1).
        W, H = self.resolution
        return mi.Point2f(
            (dr.clip(uv.x, 0, 1) * W + 0.5) / (W + 1), (dr.clip(uv.y, 0, 1) * H + 0.5) / (H + 1)
        )

    def normal(self, uv: mi.Point2f) -> mi.Vector3f:
        """Bilinearly interpolated normal at ``uv``, renormalised to unit length."""
        n = mi.Vector3f(self._normal_tex.eval(self._texcoords(uv)))
        return dr.normalize(n)

    def position(self, uv: mi.Point2f) -> mi.Point3f:
        """Bilinearly interpolated position at ``uv``."""
        return mi.Point3f(self._position_tex.eval(self._texcoords(uv)))
