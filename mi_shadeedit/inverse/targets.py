"""What the user asks for: target images and painted strokes, checked and prepared as views.

A :class:`Target` is an image of how the object should look; :class:`Strokes` are painted in
image space ("highlight here", "darker here"). Each checks its own fields when made, and
:func:`prepare` checks every field again and what needs the scene (a
:class:`~mi_shadeedit.errors.ShadeEditError` naming it) and turns each into a :class:`View`:
a sensor, what it wants, which pixels count, and its loss (:meth:`View.loss`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import mitsuba as mi
import numpy as np

from ..errors import ShadeEditError, checked_calls
from ..fileio import MAX_PIXELS, MAX_SIDE
from .images import blur, coverage


@checked_calls
@dataclass
class Target:
    """An image of how the object should look.

    Parameters
    ----------
    image
        ``(H, W, 3)`` (or ``(H, W)`` grey; a fourth channel is ignored) linear image, like
        :meth:`Session.render`'s, or rendered elsewhere (Mitsuba with another light or
        material, a paint program's linear EXR).
    sensor
        The camera it is seen from (default: the scene's camera at the image's size).
    mask
        ``(H, W)`` weights (or bools) of the pixels that count, multiplied by the object's
        coverage (default: every pixel of the object).
    weight
        Weight of this target in the loss.
    light
        Direction the (one directional) light travels for this target (default: the scene's).
    outside
        What the object's pixels outside ``mask`` want: ``None`` (they do not count; the
        default) or ``"unchanged"`` (the look the solve starts from: "this part like the
        image, the rest as it is").
    """

    image: np.ndarray
    sensor: mi.Sensor | None = None
    mask: np.ndarray | None = None
    weight: float = 1.0
    light: tuple[float, float, float] | None = None
    outside: str | None = None

    def __post_init__(self):
        _own_fields(self, "Target")  # what needs no scene, checked when made


@checked_calls
@dataclass
class Strokes:
    """Strokes painted in image space: "highlight here", "darker here".

    Parameters
    ----------
    mask
        ``(H, W)`` weights (or bools) of the painted pixels.
    value
        The wanted linear value there: a grey level, RGB, or an ``(H, W[, 3])`` image. Default,
        from the render when the solve starts: for ``sign=+1`` the highlight as it looks now,
        moved so that its peak lies at the strokes' centroid ("this highlight, here"),
        matched on the strokes, and no brighter than that where the highlight's core was
        (moved, not copied); for ``sign=-1`` half the painted pixels' mean ("half as
        bright").
    sign
        ``+1``: at least ``value`` ("highlight here", "brighter"); ``-1``: at most
        ``value`` ("darker here"); ``0``: exactly ``value``.
    sensor, weight, light
        As for :class:`Target`; the resolution is the mask's.
    """

    mask: np.ndarray
    value: float | tuple[float, float, float] | np.ndarray | None = None
    sign: int = 1
    sensor: mi.Sensor | None = None
    weight: float = 1.0
    light: tuple[float, float, float] | None = None

    def __post_init__(self):
        _own_fields(self, "Strokes")


@dataclass
class View:
    """One target prepared for the loss: a sensor, what it wants, and where."""

    sensor: mi.Sensor
    kind: str  # "image" or "strokes"
    coverage: np.ndarray  # (H, W) fraction of each pixel the shape covers
    weights: np.ndarray  # (H, W) pixels that count (image: coverage x mask; strokes: mask)
    want: np.ndarray | None  # (H, W, 3) image target, or None for strokes
    value: np.ndarray | None = None  # strokes: RGB, or (H, W, 3) per pixel
    sign: int | np.ndarray = 0  # strokes: per pixel +1 at least, -1 at most, 0 equal
    weight: float = 1.0
    light: np.ndarray | None = None
    mask: np.ndarray | None = None  # image: the user's mask
    outside: str | None = None  # image: None or "unchanged" (see Target)

    def loss(self, image: np.ndarray, sigma: float) -> tuple[float, np.ndarray]:
        """(loss, dloss/dimage) of this view for a rendered ``(H, W, 3)`` image.

        An image target's loss is the mean squared blurred difference
        :math:`|G_\\sigma(C (I - T))|^2` (C: the pixels that count); the blur is zero-padded,
        hence self-adjoint, so the gradient is :math:`2 C G_\\sigma(G_\\sigma(C (I - T)))`.
        A stroke's is the squared difference, on the painted pixels, between the blurred
        image and the painted value, one-sided for "at least" / "at most" strokes.
        """
        w = self.weight
        if self.kind == "image":
            c = self.weights[..., None]
            total = 3 * max(float(self.weights.sum()), 1e-12)
            r = blur(c * (image - self.want), sigma)
            return w * float(np.sum(r * r)) / total, 2 * w * c * blur(r, sigma) / total
        cover = self.coverage[..., None]
        safe = np.maximum(blur(cover, sigma), 1e-6)
        local = blur(cover * image, sigma) / safe  # the image near each pixel, on the object
        d = local - self.value
        sign = np.broadcast_to(self.sign, d.shape[:2])[..., None]
        d = np.where(sign > 0, np.minimum(d, 0), np.where(sign < 0, np.maximum(d, 0), d))
        m = self.weights[..., None]
        total = 3 * float(self.weights.sum())
        loss = w * float(np.sum(m * d * d)) / total
        return loss, 2 * w * cover * blur(m * d / safe, sigma) / total


    def residual(self, image: np.ndarray) -> np.ndarray:
        """An image target's unblurred loss as a sum of squares: the flat vector whose
        squared norm is :meth:`loss` at ``sigma = 0`` (what a Gauss-Newton step fits)."""
        c = self.weights[..., None]
        total = 3 * max(float(self.weights.sum()), 1e-12)
        return (np.sqrt(self.weight / total) * (c * (image - self.want))).ravel()


# --------------------------------------------------------------------------- checking
def _numbers(value, name: str, negative: bool = False) -> np.ndarray:
    """``value`` as a float64 array: real numbers only, finite, and >= 0 unless ``negative``."""
    if isinstance(value, str | bytes) or value is None:
        raise ShadeEditError(f"{name} must be numbers, got {type(value).__name__}")
    try:
        a = np.asarray(value)
    except (ValueError, TypeError) as e:  # ragged lists
        raise ShadeEditError(f"{name} must be an array of numbers ({e})") from None
    # Before the float64 copy: an image too big to render would not fit in memory either.
    if a.ndim >= 2 and (max(a.shape[:2]) > MAX_SIDE or a.shape[0] * a.shape[1] > MAX_PIXELS):
        raise ShadeEditError(f"{name} is {a.shape[1]}x{a.shape[0]} pixels: at most {MAX_SIDE}"
                             f" a side and 2**26 pixels")
    if a.dtype == bool:
        a = a.astype(np.float64)
    if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise ShadeEditError(f"{name} must be real numbers, got dtype {a.dtype}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise ShadeEditError(f"{name} must be finite (it has NaN or Inf)")
    if not negative and (a < 0).any():
        raise ShadeEditError(f"{name} must be >= 0")
    return a


def _weight(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ShadeEditError(f"{name} must be a number > 0, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ShadeEditError(f"{name} must be finite and > 0, got {value!r}")
    return float(value)


def _image(value, name: str) -> np.ndarray:
    a = _numbers(value, name)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    if a.ndim == 3 and a.shape[0] in (3, 4) and a.shape[2] not in (3, 4):
        raise ShadeEditError(
            f"{name} looks channels-first {a.shape}: give (H, W, 3), e.g. image.transpose(1, 2, 0)")
    if a.ndim != 3 or a.shape[2] not in (3, 4) or min(a.shape[:2]) < 1:
        raise ShadeEditError(f"{name} must be (H, W, 3) or (H, W), got shape {a.shape}")
    return a[..., :3]


def _mask(value, name: str, hw: tuple[int, int]) -> np.ndarray:
    m = _numbers(value, name)
    if m.shape != tuple(hw):
        raise ShadeEditError(f"{name} must be (H, W) = {tuple(hw)} like its image, got {m.shape}")
    return m


def _sensor(session, sensor, hw: tuple[int, int], name: str) -> mi.Sensor | None:
    """The sensor checked against the image's size (None given: the session's camera at that
    size; with no session, None)."""
    h, w = hw
    if sensor is None:
        return None if session is None else session.camera((w, h))
    if not isinstance(sensor, mi.Sensor):
        raise ShadeEditError(f"{name} sensor must be a Mitsuba sensor, got {type(sensor).__name__}")
    size = tuple(int(v) for v in sensor.film().crop_size())
    if size != (w, h):
        raise ShadeEditError(f"{name} is {w}x{h} but its sensor renders {size[0]}x{size[1]}")
    return sensor


def _own_fields(target, name: str) -> tuple:
    """Check what a :class:`Target` or :class:`Strokes` says on its own (not what needs
    the scene: its light, what its sensor sees): ``(want, mask, hw, value)``, checked."""
    want = value = None
    if isinstance(target, Target):
        want = _image(target.image, f"{name} image")
        hw = want.shape[:2]
        mask = None if target.mask is None else _mask(target.mask, f"{name} mask", hw)
        if target.outside not in (None, "unchanged"):
            raise ShadeEditError(
                f"{name} outside must be None or 'unchanged', got {target.outside!r}")
        if target.outside is not None and mask is None:
            raise ShadeEditError(f"{name} outside={target.outside!r} needs a mask")
    else:
        if target.mask is None:
            label = name if name == "Strokes" else f"{name} (Strokes)"
            raise ShadeEditError(f"{label} needs a mask of the painted pixels")
        # "Strokes mask", and "target 2 stroke mask" where the name does not say it
        field = f"{name} " if name == "Strokes" else f"{name} stroke "
        mask = _numbers(target.mask, f"{field}mask")
        if mask.ndim != 2 or min(mask.shape) < 1:
            raise ShadeEditError(f"{field}mask must be (H, W), got {mask.shape}")
        hw = mask.shape
        sign = target.sign
        if isinstance(sign, bool) or sign not in (-1, 0, 1):
            raise ShadeEditError(f"{field}sign must be -1, 0 or 1, got {sign!r}")
        if target.value is None and sign == 0:
            raise ShadeEditError(f"{name}: strokes with sign 0 need a value")
        if target.value is not None:
            value = _numbers(target.value, f"{field}value")
            given = value.shape
            if value.ndim == 2:
                value = value[..., None]
            h, w = hw
            try:
                value = np.broadcast_to(value, (h, w, 3) if value.ndim == 3 else (3,)).copy()
            except ValueError:
                raise ShadeEditError(
                    f"{field}value must be a number, RGB or a ({h}, {w}[, 3]) image,"
                    f" got shape {given}") from None
    _sensor(None, target.sensor, hw, name)
    if target.light is not None:
        _light(target.light, name, True)
    _weight(target.weight, f"{name} weight")
    return want, mask, hw, value


def _light(value, name: str, has_light: bool) -> np.ndarray | None:
    if value is None:
        return None
    if not has_light:
        raise ShadeEditError(f"{name} light needs a directional emitter in the scene")
    d = _numbers(value, f"{name} light", negative=True)
    if d.shape != (3,) or not np.linalg.norm(d) > 0:
        raise ShadeEditError(f"{name} light must be a non-zero direction (x, y, z), got {value!r}")
    return d


def prepare(session, target, editable, has_light: bool, index: int = 0) -> View:
    """Check one :class:`Target` or :class:`Strokes` and prepare it as a :class:`View`."""
    name = f"targets[{index}]"
    if not isinstance(target, Target | Strokes):
        raise ShadeEditError(
            f"{name} must be a Target or Strokes, got {type(target).__name__}")
    # Again: its fields may have been set since it was made.
    want, mask, hw, value = _own_fields(target, name)
    sensor = _sensor(session, target.sensor, hw, name)
    light = _light(target.light, name, has_light)
    weight = _weight(target.weight, f"{name} weight")
    cover = coverage(session, sensor, editable.id)
    if not cover.any():
        raise ShadeEditError(f"{name}: shape {editable.id!r} is not seen from its sensor")
    if isinstance(target, Target):
        weights = cover if mask is None else cover * mask
        if not weights.sum() > 0:
            raise ShadeEditError(f"{name} mask covers no pixel of shape {editable.id!r}")
        return View(sensor, "image", cover, weights, want, weight=weight, light=light,
                    mask=mask, outside=target.outside)

    weights = mask * (cover > 0)
    if not weights.sum() > 0:
        raise ShadeEditError(f"{name}: the strokes paint no pixel of shape {editable.id!r}")
    return View(sensor, "strokes", cover, weights, None, value, int(target.sign), weight,
                light)


def prepare_all(session, targets, editable, has_light: bool) -> list[View]:
    """Check the ``targets`` argument of :func:`solve` and prepare each as a view."""
    if isinstance(targets, Target | Strokes):
        raise ShadeEditError("targets must be a list of Target / Strokes: write [target]")
    if isinstance(targets, str | bytes | dict) or not hasattr(targets, "__iter__"):
        raise ShadeEditError(
            f"targets must be a list of Target / Strokes, got {type(targets).__name__}")
    targets = list(targets)
    if not targets:
        raise ShadeEditError("solve needs at least one Target or Strokes")
    return [prepare(session, t, editable, has_light, i) for i, t in enumerate(targets)]


def fill_defaults(views: list[View], images: list[np.ndarray]) -> None:
    """What the views want that comes from the first render: the pixels outside a mask
    with ``outside="unchanged"`` (see :class:`Target`), default stroke values (see
    :class:`Strokes`)."""
    for view, img in zip(views, images, strict=True):
        if view.kind == "image" and view.outside == "unchanged":
            inside = view.mask[..., None] > 0
            view.want = np.where(inside, view.want, img)
            view.weights = view.coverage * np.where(view.mask > 0, view.mask, 1.0)
            continue
        if view.kind != "strokes" or view.value is not None:
            continue
        m = view.weights
        if view.sign < 0:  # half as bright
            view.value = 0.5 * (m[..., None] * img).sum(axis=(0, 1)) / m.sum()
            continue
        # The highlight as it looks now, its peak moved to the strokes' centroid, on the
        # strokes; where its core was, at most that (moved, not copied).
        from scipy.ndimage import distance_transform_edt, shift

        lum = img.mean(axis=2)
        on = view.coverage >= 1
        peak = np.unravel_index(int(np.argmax(np.where(on, lum, -np.inf))), lum.shape)
        base = float(np.median(lum[on]))
        core = on & (lum > lum[peak] - 0.25 * (lum[peak] - base))
        yy, xx = np.mgrid[0:m.shape[0], 0:m.shape[1]]
        centre = ((m * yy).sum() / m.sum(), (m * xx).sum() / m.sum())
        move = (centre[0] - peak[0], centre[1] - peak[1], 0)
        view.value = shift(img * view.coverage[..., None], move, order=1, mode="constant")
        was = core & (distance_transform_edt(m <= 0) > 2)
        view.weights = np.where(was, 1.0, m)
        view.sign = np.where(was, -1, 0)
