"""A scene, its edit stack, rendering, undo/redo and picking: what the CLI and the editor drive."""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from . import register
from .bsdf import LOOKUP_ATTRIBUTE, bsdf_class, load_dict, load_file, set_to_world
from .edits import Drag, Edits
from .errors import ShadeEditError


def mitsuba_message(e: Exception) -> str:
    """Mitsuba's exception text as one line (no source locations, no Python tracebacks)."""
    text = re.sub(r"\[[\w.]+:\d+\]\s*", "", str(e)).strip()
    if "Traceback" in text:
        head, _, tail = text.partition("Traceback")
        last = [ln for ln in tail.splitlines() if ln.strip()][-1].strip()
        last = re.sub(r"^\w*Error:\s*", "", last)
        text = head.rstrip(": ") + ": " + last
    return " ".join(text.split())


class Session:
    """An editable scene: edit stack, rendering and pixel picking.

    Parameters
    ----------
    scene_path
        A Mitsuba XML scene with at least one mesh using the ``shadeedit`` BSDF and carrying
        the ``vertex_lookup`` attribute.
    variant
        Mitsuba variant (default: the active one, else ``llvm_ad_rgb``).
    shape
        Id of the shape to edit (default: the first editable one).
    mode
        Edit composition, ``"sequential"`` (default) or ``"paper"``.
    **scene_params
        Values for the scene's ``<default>`` parameters, like Mitsuba's ``-D key=value``.

    Examples
    --------
    >>> s = Session("scenes/sphere.xml", width=256, height=256)
    >>> s.drag_pixels((100, 90), (140, 120))
    >>> image = s.render(spp=8)          # (256, 256, 3) float32
    """

    def __init__(
        self,
        scene_path: str | os.PathLike,
        variant: str | None = None,
        shape: str | None = None,
        mode: str = "sequential",
        **scene_params,
    ):
        register(variant)
        path = Path(scene_path)
        if not path.is_file():
            raise ShadeEditError(f"scene file not found: {path}")
        self.scene_path = path
        try:
            self.scene = load_file(path, **scene_params)
        except Exception as e:  # Mitsuba reports every load problem as RuntimeError
            raise ShadeEditError(f"cannot load scene {path}: {mitsuba_message(e)}") from None
        self.params = mi.traverse(self.scene)
        self.shape, self.bsdf = self._editable_shape(shape)
        self._key = self._param_key(self.shape, LOOKUP_ATTRIBUTE)
        #: Object-space rest positions X of the vertices (the unedited lookup attribute).
        self.rest = np.array(self.params[self._key], dtype=np.float32).reshape(-1, 3)
        self._rest_dr = mi.Point3f(*self.rest.T)
        world = np.array(self.params[self._param_key(self.shape, "vertex_positions")])
        #: Object-to-world matrix (4x4), fitted from rest and world vertex positions.
        self.to_world = _fit_affine(self.rest, world.reshape(-1, 3), self.shape.id())
        self._to_object = np.linalg.inv(self.to_world)
        set_to_world(self.bsdf, self.to_world)
        self.surface = self.bsdf.surface
        self.edits = Edits(mode=mode)
        self._sensors: dict = {}

    # ------------------------------------------------------------ set-up
    def _editable_shape(self, shape_id: str | None):
        shapes = self.scene.shapes()
        plugin = bsdf_class()
        shaded = [s for s in shapes if isinstance(s.bsdf(), plugin)]
        if shape_id is not None:
            shaded = [s for s in shaded if s.id() == shape_id]
            if not shaded:
                raise ShadeEditError(
                    f"scene {self.scene_path} has no shape {shape_id!r} with a shadeedit material"
                )
        if not shaded:
            raise ShadeEditError(
                f"scene {self.scene_path} has no shape with a shadeedit material"
                " (use <bsdf type=\"shadeedit\"> on the object to edit)"
            )
        for s in shaded:
            if s.is_mesh() and s.has_attribute(LOOKUP_ATTRIBUTE):
                return s, s.bsdf()
        raise ShadeEditError(
            f"shape {shaded[0].id()!r} in {self.scene_path} has no {LOOKUP_ATTRIBUTE} attribute:"
            " it must be a mesh whose PLY has lookup_x/y/z (see mi_shadeedit.geometry.uvsphere)"
        )

    def _param_key(self, obj, name: str) -> str:
        for key, (_, _, node, _) in self.params.properties.items():
            if node is obj and key.rsplit(".", 1)[-1] == name:
                return key
        raise ShadeEditError(f"shape {obj.id()!r} exposes no parameter {name!r}")

    # ------------------------------------------------------------- edits
    def apply(self) -> None:
        """Write L(X) of the current edit stack into the mesh attribute."""
        lookup = self.edits.lookup_dr(self._rest_dr, self.surface)
        self.params[self._key] = dr.ravel(lookup)
        self.params.update()

    def drag(self, source, target, **kernel_args) -> Drag:
        """Add a drag from ``source`` to ``target`` (object-space surface points).

        ``kernel_args``: ``kernel`` ("wendland" or "inverse"; default: the edit mode's, see
        :attr:`Edits.default_kernel`) and ``radius`` (default ``3 |A - B|``).
        """
        kernel_args.setdefault("kernel", self.edits.default_kernel)
        drag = Drag(source, target, **kernel_args).on(self.surface)
        self.edits.push(drag)
        self.apply()
        return drag

    def drag_pixels(self, start, end, resolution=None, sensor=None, **kernel_args) -> Drag:
        """Drag from pixel ``start`` to pixel ``end`` ((x, y), x right, y down).

        The start must lie on the edited object; an end off the object drags to the object
        point nearest its ray. Pixels are the scene camera's at ``resolution``, or ``sensor``'s.
        """
        a = self.pick(*start, resolution=resolution, sensor=sensor)
        if a is None:
            raise ShadeEditError(f"pixel {tuple(start)} is not on the edited object")
        b = self.pick(*end, resolution=resolution, nearest=True, sensor=sensor)
        return self.drag(a, b, **kernel_args)

    def undo(self) -> Drag | None:
        """Remove the newest drag (None if there is none)."""
        g = self.edits.undo()
        self.apply()
        return g

    def redo(self) -> Drag | None:
        """Re-apply the last undone drag (None if there is none)."""
        g = self.edits.redo()
        self.apply()
        return g

    def save_edits(self, path: str | os.PathLike) -> None:
        """Write the edit stack as JSON (atomically)."""
        self.edits.save(path)

    def load_edits(self, path: str | os.PathLike) -> None:
        """Replace the edit stack by an edit file's (validated against this surface first)."""
        loaded = Edits.load(path)
        try:
            drags = [g.on(self.surface) for g in loaded.drags]
        except ShadeEditError as e:
            raise ShadeEditError(f"{path}: {e}") from None
        self.edits = Edits(drags, loaded.mode)
        self.apply()

    # ----------------------------------------------------------- cameras
    @property
    def sensor(self) -> mi.Sensor:
        return self.scene.sensors()[0]

    @property
    def resolution(self) -> tuple[int, int]:
        """The scene film's (width, height)."""
        return tuple(int(x) for x in self.sensor.film().crop_size())

    def camera(
        self,
        resolution=None,
        azimuth: float = 0.0,
        elevation: float = 0.0,
        alpha: bool = False,
    ) -> mi.Sensor:
        """A perspective sensor like the scene's, at ``resolution``, orbited about the object.

        ``azimuth`` turns about the camera's up axis, ``elevation`` raises it (degrees). With
        ``alpha``, its film also records coverage (RGBA).
        """
        res = tuple(int(x) for x in (resolution or self.resolution))
        if len(res) != 2 or min(res) < 1:
            raise ShadeEditError(f"resolution must be two positive integers, got {resolution}")
        key = (res, float(azimuth), float(elevation), bool(alpha))
        if res == self.resolution and not azimuth and not elevation and not alpha:
            return self.sensor
        if key not in self._sensors:
            if len(self._sensors) >= 16:  # an orbiting editor makes a new one per frame
                self._sensors.pop(next(iter(self._sensors)))
            sp = mi.traverse(self.sensor)
            m = np.array(self.sensor.world_transform().matrix, dtype=np.float64).reshape(4, 4)
            origin, up = m[:3, 3], m[:3, 1]
            center = self.to_world[:3, 3]
            origin = _orbit(origin, center, up, math.radians(azimuth), math.radians(elevation))
            self._sensors[key] = load_dict({
                "type": "perspective",
                "fov_axis": "x",
                "fov": float(sp["x_fov"][0]),
                "near_clip": float(sp["near_clip"]),
                "far_clip": float(sp["far_clip"]),
                "to_world": mi.ScalarTransform4f().look_at(origin=origin, target=center, up=up),
                "film": {
                    "type": "hdrfilm",
                    "width": res[0],
                    "height": res[1],
                    "pixel_format": "rgba" if alpha else "rgb",
                    "rfilter": {"type": "box"},
                },
                "sampler": {"type": "independent"},
            })
        return self._sensors[key]

    def pick(
        self,
        x: float,
        y: float,
        resolution=None,
        nearest: bool = False,
        sensor: mi.Sensor | None = None,
    ):
        """Object-space surface point under pixel (x, y), or None if the ray misses the object.

        With ``nearest``, a miss gives the object point nearest the ray instead. The pixel is
        one of ``sensor`` (default: the scene's camera at ``resolution``).
        """
        try:
            x, y = float(x), float(y)
        except (TypeError, ValueError):
            raise ShadeEditError(f"pixel coordinates must be numbers, got ({x!r}, {y!r})") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ShadeEditError(f"pixel coordinates must be finite, got ({x}, {y})")
        sensor = sensor or self.camera(resolution)
        w, h = (int(v) for v in sensor.film().crop_size())
        # Opaque: a literal pixel position would compile new kernels for every pick.
        position = dr.opaque(mi.Point2f, ((x + 0.5) / w, (y + 0.5) / h))
        ray, _ = sensor.sample_ray(0.0, 0.5, position, mi.Point2f(0.5))
        si = self.scene.ray_intersect(ray)
        hit = bool(dr.all(si.is_valid() & (si.shape == mi.ShapePtr(self.shape))))
        if hit:
            p_world = np.array(si.p, dtype=np.float64).ravel()
        elif nearest:
            o, d = np.array(ray.o).ravel(), np.array(ray.d).ravel()
            c = self.to_world[:3, 3]
            p_world = o + max(np.dot(c - o, d), 0.0) * d
        else:
            return None
        p_obj = (self._to_object @ np.append(p_world, 1.0))[:3]
        return tuple(float(v) for v in self.surface.project_np(p_obj[None])[0])

    # --------------------------------------------------------- rendering
    def render(
        self,
        spp: int | None = None,
        resolution=None,
        seed: int = 0,
        sensor: mi.Sensor | None = None,
        progress: bool = False,
        background=None,
    ) -> np.ndarray:
        """Render the current edits; returns an ``(H, W, 3)`` float32 array.

        With ``progress``, renders in passes (different seeds) and shows a tqdm bar once the
        render is estimated to take over a second. ``background`` (a grey level or an RGB
        triple, linear) fills what no ray hits, blended by coverage at the silhouette; the
        light in the scene is unchanged (an unlit side shows as a dark disc on it).
        """
        back = None if background is None else check_background(background)
        if sensor is None:
            sensor = self.camera(resolution, alpha=back is not None)
        elif back is not None and sensor.film().base_channels_count() != 4:
            raise ShadeEditError("background needs a sensor with an RGBA film (camera(alpha=True))")
        spp = int(spp or sensor.sampler().sample_count())
        if spp < 1:
            raise ShadeEditError(f"spp must be at least 1, got {spp}")
        if not progress or spp == 1:
            image = np.array(mi.render(self.scene, sensor=sensor, spp=spp, seed=seed))
        else:
            image = self._render_passes(sensor, spp, seed)
        if not np.isfinite(image).all():
            raise ShadeEditError("the render produced NaN or Inf values; nothing was written")
        if back is not None:
            # RGB misses contribute nothing (premultiplied); alpha is the covered fraction.
            image = image[..., :3] + (1 - image[..., 3:4]) * back
        return image[..., :3].astype(np.float32)  # an RGBA sensor without a background

    def _render_passes(self, sensor, spp: int, seed: int) -> np.ndarray:
        passes = min(spp, 16)
        counts = [spp // passes + (i < spp % passes) for i in range(passes)]
        total, bar = None, None
        start = time.perf_counter()
        for i, n in enumerate(counts):
            img = np.array(mi.render(self.scene, sensor=sensor, spp=n, seed=seed * 65537 + i))
            total = img * n if total is None else total + img * n
            if bar is None and (time.perf_counter() - start) * passes / (i + 1) > 1.0:
                from tqdm import tqdm

                bar = tqdm(total=spp, initial=sum(counts[: i + 1]), unit="spp", desc="render")
            elif bar is not None:
                bar.update(n)
        if bar is not None:
            bar.close()
        return total / spp


def check_background(value) -> np.ndarray:
    """A background colour: a finite, non-negative grey level or RGB triple."""
    try:
        rgb = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).astype(np.float32)
    except (TypeError, ValueError):
        raise ShadeEditError(f"background must be a number or 3 numbers, got {value!r}") from None
    if not (np.isfinite(rgb).all() and (rgb >= 0).all()):
        raise ShadeEditError(f"background must be finite and >= 0, got {rgb.tolist()}")
    return rgb


def _fit_affine(rest: np.ndarray, world: np.ndarray, name: str) -> np.ndarray:
    """The 4x4 affine M with world = M [rest; 1], by least squares over the vertices."""
    X = np.concatenate([rest, np.ones((len(rest), 1))], axis=1).astype(np.float64)
    sol, *_ = np.linalg.lstsq(X, world.astype(np.float64), rcond=None)
    M = np.eye(4)
    M[:3, :] = sol.T
    err = np.abs(X @ sol - world).max()
    scale = max(np.abs(world).max(), 1.0)
    if not np.isfinite(M).all() or err > 1e-3 * scale or abs(np.linalg.det(M)) < 1e-12:
        raise ShadeEditError(
            f"shape {name!r}: its {LOOKUP_ATTRIBUTE} attribute is not an affine image of its"
            " vertices; it must hold the rest (file) positions"
        )
    return M


def _orbit(origin, center, up, azimuth: float, elevation: float) -> np.ndarray:
    """Rotate ``origin`` about ``center``: by azimuth about ``up``, then up by elevation."""

    def rotate(v, axis, angle):
        axis = axis / np.linalg.norm(axis)
        return (
            v * math.cos(angle)
            + np.cross(axis, v) * math.sin(angle)
            + axis * np.dot(axis, v) * (1 - math.cos(angle))
        )

    up = up / np.linalg.norm(up)
    v = rotate(origin - center, up, azimuth)
    right = np.cross(v, up)
    if np.linalg.norm(right) > 1e-9 and elevation:
        v = rotate(v, right, elevation)
    return center + v
