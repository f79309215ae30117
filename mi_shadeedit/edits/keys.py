r"""Keyframes on an edit's parameters: the edit as it changes over a shot.

An edit's *keys* are, per parameter, values at frames. At frame f a parameter with keys takes

.. math:: v(f) = v_a + \frac{f - f_a}{f_b - f_a}\,(v_b - v_a)

between its neighbouring keys :math:`f_a \le f \le f_b` (piecewise linear), the first key's
value before the first key and the last's after the last; a parameter without keys keeps the
edit's own value. Numbers and vectors interpolate component by component; a point of the
edit (a drag's source and target, an operator's centre) interpolates on the straight line
between its keys and is then snapped onto the surface, so that it stays a surface point.
Which parameters can take keys follows from the edit kind: every number and 3-vector field
(a drag's ``source``, ``target``, ``radius``; a scale's ``center``, ``factor``, ``radius``;
a rotate's ``angle``; ...), never the kernel or the distance.

In an edit file (version 3) an edit's keys are one more field::

    {"type": "drag", "source": [...], "target": [...], "radius": 0.3,
     "keys": {"target": [[0, [x, y, z]], [12, [x, y, z]]], "radius": [[0, 0.3], [24, 0.5]]}}
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ShadeEditError
from ..values import show
from .base import Edit, snap_edits

__all__ = ["Keys", "animatable", "MAX_KEYS"]

#: The most keys one parameter may hold.
MAX_KEYS = 100_000


def animatable(edit: Edit) -> dict[str, str]:
    """The parameters of ``edit`` that take keys: name -> ``"number"``, ``"point"`` (a
    surface point, snapped) or ``"vector"``."""
    points = [tuple(p) for p in edit.points()]
    out = {}
    for f in dataclasses.fields(edit):
        value = getattr(edit, f.name)
        if isinstance(value, bool) or f.name in ("kernel", "distance"):
            continue
        if isinstance(value, int | float) or (f.name == "radius" and value is None):
            out[f.name] = "number"
        elif isinstance(value, tuple) and len(value) == 3:
            out[f.name] = "point" if tuple(value) in points else "vector"
    return out


def _value(value, kind: str, what: str):
    """A key's value checked: a finite number or three finite numbers."""
    if kind == "number":
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise ShadeEditError(f"{what} must be a number, got {show(value)}")
        if not math.isfinite(value):
            raise ShadeEditError(f"{what} must be finite, got {value}")
        return float(value)
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise ShadeEditError(f"{what} must be three numbers [x, y, z], got {show(value)}"
                             ) from None
    if len(v) != 3 or isinstance(value, str | bytes) or not all(map(math.isfinite, v)):
        raise ShadeEditError(f"{what} must be three finite numbers [x, y, z], got"
                             f" {show(value)}")
    return v


def _frame(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ShadeEditError(f"{what} must be a whole frame number, got {show(value)}")
    return int(value)


@dataclass(frozen=True)
class Keys:
    """The keys of one edit: per parameter, ``(frame, value)`` pairs in increasing frame.

    Build them with :meth:`checked` (from a file or a user) or :meth:`with_key`.
    """

    tracks: tuple[tuple[str, tuple[tuple[int, object], ...]], ...] = ()

    def __bool__(self) -> bool:
        return bool(self.tracks)

    @property
    def frames(self) -> list[int]:
        """Every frame that holds a key, in order."""
        return sorted({f for _, track in self.tracks for f, _ in track})

    def track(self, name: str) -> tuple[tuple[int, object], ...]:
        return dict(self.tracks).get(name, ())

    @classmethod
    def checked(cls, tracks, edit: Edit) -> Keys:
        """Keys from ``{parameter: [[frame, value], ...]}``, checked against ``edit``'s kind.

        Raises
        ------
        ShadeEditError
            Naming the parameter and key: a parameter this kind has not, a frame that is not
            a whole number, frames out of order or repeated, a value of the wrong kind or
            that the edit refuses (a radius <= 0, ...).
        """
        if not isinstance(tracks, dict):
            raise ShadeEditError(f"keys must be an object {{parameter: [[frame, value], ...]}},"
                                 f" got {show(tracks)}")
        kinds = animatable(edit)
        out = []
        for name, track in tracks.items():
            if name not in kinds:
                raise ShadeEditError(
                    f"keys: a {edit.type} has no parameter {name!r} that takes keys (it has"
                    f" {', '.join(kinds)})")
            if not isinstance(track, list | tuple) or not track:
                raise ShadeEditError(f"keys of {name!r} must be a non-empty list of"
                                     f" [frame, value] pairs, got {show(track)}")
            if len(track) > MAX_KEYS:
                raise ShadeEditError(f"keys of {name!r}: {len(track)} keys; at most {MAX_KEYS}")
            pairs = []
            for i, pair in enumerate(track):
                what = f"keys of {name!r}, key {i + 1}"
                if not isinstance(pair, list | tuple) or len(pair) != 2:
                    raise ShadeEditError(f"{what} must be a [frame, value] pair, got"
                                         f" {show(pair)}")
                frame = _frame(pair[0], f"{what}: frame")
                if pairs and frame <= pairs[-1][0]:
                    raise ShadeEditError(
                        f"{what}: frame {frame} {'repeats' if frame == pairs[-1][0] else 'is'}"
                        f"{'' if frame == pairs[-1][0] else ' before'} frame {pairs[-1][0]}"
                        " (keys must be in increasing frame order, one per frame)")
                value = _value(pair[1], kinds[name], f"{what}: value")
                try:  # the edit's own checks (a radius > 0, a factor > 0, ...)
                    dataclasses.replace(edit, **{name: value})
                except ShadeEditError as e:
                    raise ShadeEditError(f"{what}: {e}") from None
                pairs.append((frame, value))
            out.append((name, tuple(pairs)))
        return cls(tuple(sorted(out)))

    def with_key(self, frame: int, values: dict, edit: Edit) -> Keys:
        """These keys with ``values`` (parameter -> value) keyed at ``frame`` (replacing keys
        already at that frame)."""
        tracks = {name: dict(track) for name, track in self.tracks}
        for name, value in values.items():
            tracks.setdefault(name, {})[frame] = value
        return Keys.checked({n: sorted(t.items()) for n, t in tracks.items()}, edit)

    def values_at(self, frame: float) -> dict:
        """Each keyed parameter's interpolated value at ``frame`` (see the module notes)."""
        out = {}
        for name, track in self.tracks:
            frames = np.array([f for f, _ in track], np.float64)
            values = [v for _, v in track]
            k = int(np.searchsorted(frames, frame, side="right"))
            if k == 0:
                out[name] = values[0]
            elif k == len(frames):
                out[name] = values[-1]
            else:
                t = (frame - frames[k - 1]) / (frames[k] - frames[k - 1])
                a, b = np.asarray(values[k - 1], float), np.asarray(values[k], float)
                v = a + t * (b - a) if t else a
                out[name] = float(v) if v.ndim == 0 else tuple(float(x) for x in v)
        return out

    def at(self, edit: Edit, frame: float, surface=None) -> Edit:
        """``edit`` at ``frame``: keyed parameters interpolated, its points snapped onto
        ``surface`` (if given)."""
        if not self.tracks:
            return edit
        moved = dataclasses.replace(edit, **self.values_at(frame))
        if surface is not None:
            moved = snap_edits([moved], surface, numbered=False)[0]
        return moved

    def to_dict(self) -> dict:
        return {name: [[f, list(v) if isinstance(v, tuple) else v] for f, v in track]
                for name, track in self.tracks}
