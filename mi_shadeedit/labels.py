"""Panel labels for figures, "(a)" to "(d)", drawn from a tiny built-in bitmap font.

No font library needed: five glyphs of 5 x 7 pixels, scaled up and stamped into the image.
"""

from __future__ import annotations

import numpy as np

_GLYPHS = {
    "(": ["..#..", ".#...", "#....", "#....", "#....", ".#...", "..#.."],
    ")": ["..#..", "...#.", "....#", "....#", "....#", "...#.", "..#.."],
    "a": [".....", ".....", ".###.", "....#", ".####", "#...#", ".####"],
    "b": ["#....", "#....", "####.", "#...#", "#...#", "#...#", "####."],
    "c": [".....", ".....", ".####", "#....", "#....", "#....", ".####"],
    "d": ["....#", "....#", ".####", "#...#", "#...#", "#...#", ".####"],
}


def label(image: np.ndarray, text: str, scale: int = 2, value: float = 1.0) -> np.ndarray:
    """A copy of ``image`` (H, W, 3) with ``text`` in its top-left corner."""
    out = image.copy()
    x = 2 * scale
    for ch in text:
        glyph = np.array([[c == "#" for c in row] for row in _GLYPHS[ch]])
        mask = np.kron(glyph, np.ones((scale, scale), bool))
        h, w = mask.shape
        region = out[2 * scale:2 * scale + h, x:x + w]
        region[mask[: region.shape[0], : region.shape[1]]] = value
        x += w + scale
    return out
