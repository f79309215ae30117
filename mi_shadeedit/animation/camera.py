"""Camera paths over a shot: the scene's camera, a turntable, or cameras keyed per frame.

A keyed path is a JSON file (or the same dictionary)::

    {"keys": [{"frame": 0,  "origin": [0, -4, 1], "target": [0, 0, 0], "up": [0, 0, 1]},
              {"frame": 24, "origin": [3, -3, 1], "target": [0, 0, 0.2]}]}

``origin``, ``target`` and ``up`` interpolate linearly between keys (``up`` defaults to the
previous key's, the first key's to +z); before the first key the first one holds, after the
last the last one. A turntable turns the scene's camera about the object's centre by
``degrees`` over the shot, about the camera's up axis (360: one full turn, the last frame one
step short of the first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..cameras import orbit
from ..errors import ShadeEditError
from ..values import number, point3, read_json, show

__all__ = ["CameraPath"]


@dataclass(frozen=True)
class CameraPath:
    """Where the camera is at each frame of a shot.

    Use :meth:`still`, :meth:`turntable` or :meth:`keyed` (:meth:`load` for a file).
    """

    kind: str = "still"
    degrees: float = 0.0
    keys: tuple = ()  # ((frame, origin, target, up), ...) for a keyed path

    @classmethod
    def still(cls) -> CameraPath:
        """The scene's own camera at every frame."""
        return cls()

    @classmethod
    def turntable(cls, degrees: float = 360.0) -> CameraPath:
        """The scene's camera turned by ``degrees`` over the shot about the object's centre."""
        return cls("turntable", number(degrees, "orbit degrees", lo=-36000, hi=36000))

    @classmethod
    def keyed(cls, data) -> CameraPath:
        """Cameras keyed at frames: ``{"keys": [{"frame", "origin", "target", "up"}, ...]}``.

        Raises
        ------
        ShadeEditError
            Naming the key: a missing or bad field, frames out of order or repeated, an
            origin at its target, an up along the view.
        """
        if not isinstance(data, dict) or not isinstance(data.get("keys"), list):
            raise ShadeEditError(
                "a camera path must be an object {\"keys\": [{\"frame\": 0, \"origin\": [...],"
                f" \"target\": [...]}}, ...]}}, got {show(data)}")
        unknown = set(data) - {"keys"}
        if unknown:
            raise ShadeEditError(f"camera path: unknown field(s) {', '.join(sorted(unknown))}")
        if not data["keys"]:
            raise ShadeEditError("camera path: \"keys\" is empty (give at least one key)")
        keys, up = [], (0.0, 0.0, 1.0)
        for i, k in enumerate(data["keys"]):
            what = f"camera key {i + 1}"
            if not isinstance(k, dict):
                raise ShadeEditError(f"{what} must be an object, got {show(k)}")
            unknown = set(k) - {"frame", "origin", "target", "up"}
            if unknown:
                raise ShadeEditError(f"{what}: unknown field(s) {', '.join(sorted(unknown))}")
            for field in ("frame", "origin", "target"):
                if field not in k:
                    raise ShadeEditError(f"{what} has no \"{field}\"")
            frame = k["frame"]
            if isinstance(frame, bool) or not isinstance(frame, int):
                raise ShadeEditError(f"{what}: frame must be a whole number, got {show(frame)}")
            if keys and frame <= keys[-1][0]:
                raise ShadeEditError(
                    f"{what}: frame {frame} {'repeats' if frame == keys[-1][0] else 'comes'}"
                    f"{'' if frame == keys[-1][0] else ' before'} frame {keys[-1][0]}"
                    " (camera keys must be in increasing frame order)")
            origin = point3(k["origin"], f"{what}: origin")
            target = point3(k["target"], f"{what}: target")
            up = point3(k.get("up", up), f"{what}: up")
            view = np.subtract(target, origin)
            if np.linalg.norm(view) == 0:
                raise ShadeEditError(f"{what}: origin and target are the same point")
            if np.linalg.norm(np.cross(view, up)) <= 1e-9 * np.linalg.norm(view) * max(
                    np.linalg.norm(up), 1e-300):
                raise ShadeEditError(f"{what}: up {list(up)} is along the view direction")
            keys.append((frame, origin, target, up))
        return cls("keyed", keys=tuple(keys))

    @classmethod
    def load(cls, path) -> CameraPath:
        """A keyed path from a JSON file (see :meth:`keyed`)."""
        data = read_json(path, "camera path")
        try:
            return cls.keyed(data)
        except ShadeEditError as e:
            raise ShadeEditError(f"{path}: {e}") from None

    # ------------------------------------------------------------ frames
    def to_world(self, frame: float, frames, base: np.ndarray, center) -> np.ndarray | None:
        """The camera-to-world matrix at ``frame`` (None: the scene's camera as it is).

        ``frames``: the frames the shot spans (a turntable spreads its turn over their range,
        whichever of them are rendered); ``base``: the
        scene camera's matrix; ``center``: what a turntable turns about (world).
        """
        if self.kind == "still":
            return None
        if self.kind == "turntable":
            # Over the frames' range, one step past the last (360: the loop closes).
            frames = sorted(frames)
            step = min(np.diff(frames)) if len(frames) > 1 else 1
            t = (frame - frames[0]) / (frames[-1] - frames[0] + step)
            return orbit(base, center, math.radians(self.degrees * t), 0.0)
        return _look_at(*self._keyed(frame))

    def _keyed(self, frame: float):
        frames = np.array([k[0] for k in self.keys], np.float64)
        i = int(np.searchsorted(frames, frame, side="right"))
        if i == 0:
            return self.keys[0][1:]
        if i == len(frames):
            return self.keys[-1][1:]
        a, b = self.keys[i - 1], self.keys[i]
        t = (frame - a[0]) / (b[0] - a[0])
        return tuple(np.asarray(a[j], float) + t * (np.asarray(b[j], float)
                                                    - np.asarray(a[j], float))
                     for j in (1, 2, 3))


def _look_at(origin, target, up) -> np.ndarray:
    """Mitsuba's look-at camera matrix (x to the left, as its ``lookat`` transform)."""
    import mitsuba as mi

    m = mi.ScalarTransform4f().look_at(origin=[float(v) for v in origin],
                                       target=[float(v) for v in target],
                                       up=[float(v) for v in up])
    return np.array(m.matrix, np.float64).reshape(4, 4)
