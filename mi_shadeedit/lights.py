"""Lights Mitsuba would render without complaint but wrongly: refused when a scene loads.

A directional light whose direction is zero has a non-finite transform and lights nothing
(a black image); a negative strength gives negative pixels. Both are input mistakes (a
``light=0,0,0`` or ``irradiance=-1`` scene parameter), said as one line before anything is
rendered.
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np

from .errors import ShadeEditError

#: An emitter's parameters that hold its strength as one value (spectra given as numbers or
#: RGB; textures are not looked into: an HDR image may hold slightly negative pixels).
STRENGTHS = ("irradiance.value", "radiance.value", "intensity.value", "scale")


def check_lights(scene: mi.Scene) -> None:
    """Refuse the scene's lights with a zero or non-finite direction or transform, or a
    strength that is negative or not finite.

    Raises
    ------
    ShadeEditError
        Naming the light and what is wrong with it.
    """
    for i, emitter in enumerate(scene.emitters()):
        name = emitter.id() or f"light {i}"
        try:
            m = np.array(emitter.world_transform().matrix, dtype=np.float64)
        except (AttributeError, RuntimeError, TypeError):
            m = None
        if m is not None and not np.isfinite(m).all():
            raise ShadeEditError(
                f"{name} has a zero or non-finite direction or transform (its to_world holds"
                " NaN or Inf); nothing was rendered")
        params = mi.traverse(emitter)
        for key in params.keys():
            if key not in STRENGTHS:
                continue
            try:
                values = np.array(params[key], dtype=np.float64).ravel()
            except (TypeError, ValueError, RuntimeError):
                continue
            if values.size and not (np.isfinite(values).all() and (values >= 0).all()):
                what = key.split(".")[0]
                raise ShadeEditError(
                    f"{name}: its {what} must be finite and >= 0, got"
                    f" {np.round(values, 6).tolist()}; nothing was rendered")
