r"""Drag edits, their kernels and composition (DESIGN §2), vectorised in Dr.Jit.

A drag (A, B) makes the surface at B show what the unedited surface showed at A. Every
surface point X gets a *lookup point* L(X); the plugin shades X with the vertex-map normal at
L(X). One drag is the warp

.. math:: W(X) = \mathrm{proj}\big(X + w(|X - B|)\,(A - B)\big)        \qquad (1, 2)

- ``sequential`` (default): :math:`L = W_1 \circ W_2 \circ \dots \circ W_n` (W_n acts first),
  so the newest drag maps B to what the user saw at A.
- ``paper``: the literal sum of equation (1),
  :math:`L(X) = \mathrm{proj}(X + \sum_k w_k(|X - B_k|) (A_k - B_k))`.

Drag values live in one Float buffer read with ``dr.gather`` inside a symbolic loop, so a
single compiled kernel serves any number of vertices, any number of drags and any values. A
SIMD packet of points outside a drag's radius skips that drag (``dr.if_stmt``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

import drjit as dr
import mitsuba as mi
import numpy as np

from .errors import ShadeEditError
from .fileio import atomic_output
from .geometry import Sphere, Surface
from .variant import ensure_variant

EDIT_FILE_VERSION = 1
MODES = ("sequential", "paper")
KERNELS = ("wendland", "inverse")
#: Default radius, as a multiple of the drag length.
DEFAULT_RADIUS_FACTOR = 3.0
#: Source and target may lie at most this fraction of the surface size off the surface.
SURFACE_TOLERANCE = 0.05

# Floats per drag in the packed buffer (see pack).
_STRIDE = 8


def wendland(d: mi.Float, r: mi.Float) -> mi.Float:
    r"""Wendland C2 kernel: :math:`w(d) = (1 - d/r)^4 (1 + 4 d/r)` for :math:`d < r`, else 0.

    Smooth, :math:`w(0) = 1`, and exactly zero beyond ``r``.
    """
    t = d / r
    s = 1 - t
    s2 = s * s
    return dr.select(t < 1, s2 * s2 * (1 + 4 * t), 0.0)


def inverse(d: mi.Float, r: mi.Float) -> mi.Float:
    r"""The paper's inverse-distance kernel (2), clamped to be finite: :math:`w = \min(1, r/d)`."""
    return dr.select(d > r, r / d, 1.0)


def _kernel(kernel_id: mi.UInt32, d: mi.Float, r: mi.Float) -> mi.Float:
    return dr.select(kernel_id == 0, wendland(d, r), inverse(d, r))


def _finite_point(value, what: str) -> tuple[float, float, float]:
    try:
        p = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise ShadeEditError(f"{what} must be 3 numbers, got {value!r}") from None
    if len(p) != 3:
        raise ShadeEditError(f"{what} must be 3 numbers, got {len(p)}")
    if not all(math.isfinite(x) for x in p):
        raise ShadeEditError(f"{what} must be finite, got {list(p)}")
    return p


@dataclass(frozen=True)
class Drag:
    """One drag edit: the surface at ``target`` (B) shows what ``source`` (A) showed.

    Parameters
    ----------
    source, target
        Object-space points on the surface.
    kernel
        ``"wendland"`` (default, compact support) or ``"inverse"`` (the paper's, clamped).
    radius
        Kernel radius in object units; default ``3 |A - B|``.
    """

    source: tuple[float, float, float]
    target: tuple[float, float, float]
    kernel: str = "wendland"
    radius: float | None = None

    def __post_init__(self):
        a = _finite_point(self.source, "drag source")
        b = _finite_point(self.target, "drag target")
        object.__setattr__(self, "source", a)
        object.__setattr__(self, "target", b)
        if self.kernel not in KERNELS:
            raise ShadeEditError(f"unknown kernel {self.kernel!r}; use one of {', '.join(KERNELS)}")
        radius = self.radius
        if radius is None:
            radius = DEFAULT_RADIUS_FACTOR * math.dist(a, b) or 1e-6
        try:
            radius = float(radius)
        except (TypeError, ValueError):
            raise ShadeEditError(f"drag radius must be a number, got {self.radius!r}") from None
        if not (math.isfinite(radius) and radius > 0):
            raise ShadeEditError(f"drag radius must be positive and finite, got {radius}")
        object.__setattr__(self, "radius", radius)

    @property
    def move(self) -> tuple[float, float, float]:
        """D = A - B, the move vector of equation (1) under backward lookup."""
        return tuple(a - b for a, b in zip(self.source, self.target, strict=True))

    def on(self, surface: Surface) -> Drag:
        """This drag with source and target snapped onto ``surface``.

        Raises
        ------
        ShadeEditError
            If either point lies farther than ``SURFACE_TOLERANCE * surface.size`` from it.
        """
        pts = np.array([self.source, self.target])
        dist = surface.distance(pts)
        for name, p, d in zip(("source", "target"), pts, dist, strict=True):
            if math.isinf(d):
                raise ShadeEditError(
                    f"drag {name} {p.round(4).tolist()} has no nearest point on {surface!r}")
            if d > SURFACE_TOLERANCE * surface.size:
                raise ShadeEditError(
                    f"drag {name} {p.round(4).tolist()} is {d:.3g} off the surface {surface!r}"
                    " (edit points are object-space points on the surface)"
                )
        # Points already on the surface stay as given, so that save -> load is exact.
        snapped = np.where((dist > 1e-6 * surface.size)[:, None], surface.project_np(pts), pts)
        a, b = (tuple(float(v) for v in p) for p in snapped)
        return Drag(a, b, self.kernel, self.radius)

    def to_dict(self) -> dict:
        return {
            "type": "drag",
            "source": list(self.source),
            "target": list(self.target),
            "kernel": self.kernel,
            "radius": self.radius,
        }

    @classmethod
    def from_dict(cls, d) -> Drag:
        if not isinstance(d, dict) or d.get("type") != "drag":
            raise ShadeEditError(f"each edit must be an object with \"type\": \"drag\", got {d!r}")
        unknown = set(d) - {"type", "source", "target", "kernel", "radius"}
        if unknown:
            raise ShadeEditError(f"unknown drag field(s): {', '.join(sorted(unknown))}")
        for key in ("source", "target"):
            if key not in d:
                raise ShadeEditError(f"drag is missing {key!r}")
        return cls(d["source"], d["target"], d.get("kernel", "wendland"), d.get("radius"))


def pack(drags: list[Drag]) -> np.ndarray:
    """Drags as the flat float32 buffer the loop kernels gather from.

    Per drag: B and its *reach* (first), then A and the signed radius. The reach is the
    squared radius, a few ulps generous, for ``wendland`` and +inf for ``inverse`` (whose
    support is everywhere), so deciding whether a drag reaches a point takes 4 gathers and
    one comparison. The radius is negated for the ``inverse`` kernel.
    """
    out = np.zeros((len(drags), _STRIDE), dtype=np.float32)
    for i, g in enumerate(drags):
        wendland = g.kernel == "wendland"
        out[i, 0:3] = g.target
        out[i, 3] = np.float32(g.radius) ** 2 * np.float32(1 + 1e-5) if wendland else np.inf
        out[i, 4:7] = g.source
        out[i, 7] = g.radius if wendland else -g.radius
    return out.ravel()


def _gather(buf: mi.Float, k: mi.UInt32, offset: int, n: int):
    return [dr.gather(mi.Float, buf, k * _STRIDE + offset + i) for i in range(n)]


def _gather_target(buf: mi.Float, k: mi.UInt32):
    """B and the reach (squared radius, or +inf) of drag ``k``."""
    bx, by, bz, reach2 = _gather(buf, k, 0, 4)
    return mi.Point3f(bx, by, bz), reach2


def _gather_source(buf: mi.Float, k: mi.UInt32):
    """A, radius and kernel id of drag ``k``."""
    ax, ay, az, signed_r = _gather(buf, k, 4, 4)
    kernel_id = mi.UInt32(dr.select(signed_r < 0, 1, 0))
    return mi.Point3f(ax, ay, az), dr.abs(signed_r), kernel_id


def warp(x: mi.Point3f, a, b, radius, kernel_id, surface: Surface) -> mi.Point3f:
    r""":math:`W(X) = \mathrm{proj}(X + w(|X - B|)(A - B))`; X itself where it does not move.

    Returning X exactly (not proj(X)) where the move vanishes (w = 0 or A = B) keeps the rest
    of the object bit for bit unchanged.
    """
    w = _kernel(kernel_id, dr.norm(x - b), radius)
    step = mi.Vector3f(w * (a - b))
    return dr.select(dr.any(step != 0), surface.project(x + step, x), x)


def _in_support(x, b, reach2) -> mi.Bool:
    """Where the drag's kernel may be non-zero: one comparison against the packed reach.

    Most vertex-drag pairs lie outside a wendland kernel's radius; branching on this lets whole
    SIMD packets skip the kernel and the projection. Points that pass but lie outside get
    w = 0 from :func:`warp`, so results are bit for bit those without the branch.
    """
    return dr.squared_norm(x - b) < reach2


def _warp_where_supported(p, b, reach2, source, surface):
    """:func:`warp`, skipped by packets of points the drag cannot reach.

    ``source()`` returns (A, radius, kernel id): the loop gathers them only where the drag
    reaches.
    """

    def moved(p, b):
        a, r, kernel_id = source()
        return warp(p, a, b, r, kernel_id, surface)

    return dr.if_stmt(
        args=(p, b),
        cond=_in_support(p, b, reach2),
        true_fn=moved,
        false_fn=lambda p, b: mi.Point3f(p),
        label="shadeedit_warp",
    )


def _move_where_supported(x, s, b, reach2, source):
    """s + w(|X - B|) (A - B): one term of the sum in equation (1), skipped like the warp."""

    def moved(x, s, b):
        a, r, kernel_id = source()
        return mi.Vector3f(s + _kernel(kernel_id, dr.norm(x - b), r) * (a - b))

    return dr.if_stmt(
        args=(x, s, b),
        cond=_in_support(x, b, reach2),
        true_fn=moved,
        false_fn=lambda x, s, b: mi.Vector3f(s),
        label="shadeedit_move",
    )


def _project_sum(x, s, surface):
    return dr.select(dr.any(s != 0), surface.project(x + s, x), x)


def lookup_sequential(x: mi.Point3f, buf: mi.Float, count: mi.UInt32, surface: Surface):
    r""":math:`L = W_1 \circ \dots \circ W_n`: apply the newest drag first.

    A symbolic loop over the drags gathered from ``buf``: one kernel for any count.
    """

    def body(k, p):
        k = k - 1
        b, reach2 = _gather_target(buf, k)
        return k, _warp_where_supported(p, b, reach2, lambda: _gather_source(buf, k), surface)

    _, p = dr.while_loop(
        state=(mi.UInt32(count), mi.Point3f(x)),
        cond=lambda k, p: k > 0,
        body=body,
        labels=("k", "p"),
        label="shadeedit_sequential",
    )
    return p


def lookup_paper(x: mi.Point3f, buf: mi.Float, count: mi.UInt32, surface: Surface):
    r"""Equation (1) literally: :math:`L(X) = \mathrm{proj}(X + \sum_k w_k(X) D_k)`."""

    def body(k, s):
        b, reach2 = _gather_target(buf, k)
        return k + 1, _move_where_supported(x, s, b, reach2, lambda: _gather_source(buf, k))

    _, s = dr.while_loop(
        state=(mi.UInt32(0), mi.Vector3f(0)),
        cond=lambda k, s: k < count,
        body=body,
        labels=("k", "s"),
        label="shadeedit_paper",
    )
    return _project_sum(x, s, surface)


@dataclass
class Edits:
    """An ordered stack of drags with undo/redo, and the lookup L(X) it defines.

    Parameters
    ----------
    drags
        The drags, oldest first.
    mode
        ``"sequential"`` (default) or ``"paper"``.
    """

    drags: list[Drag] = field(default_factory=list)
    mode: str = "sequential"
    _redo: list[Drag] = field(default_factory=list, repr=False)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ShadeEditError(f"unknown edit mode {self.mode!r}; use one of {', '.join(MODES)}")
        self.drags = [g if isinstance(g, Drag) else Drag.from_dict(g) for g in self.drags]

    def __len__(self) -> int:
        return len(self.drags)

    @property
    def default_kernel(self) -> str:
        """The kernel of a new drag: the paper's ``inverse`` in paper mode, else ``wendland``."""
        return "inverse" if self.mode == "paper" else "wendland"

    # ---------------------------------------------------------------- stack
    def push(self, drag: Drag) -> None:
        """Add a drag on top (clears the redo history)."""
        self.drags.append(drag)
        self._redo.clear()

    def undo(self) -> Drag | None:
        """Remove the newest drag; returns it (None if there was none)."""
        if not self.drags:
            return None
        g = self.drags.pop()
        self._redo.append(g)
        return g

    def discard(self) -> Drag | None:
        """Remove the newest drag for good (not kept for redo): a drag still being made."""
        return self.drags.pop() if self.drags else None

    def redo(self) -> Drag | None:
        """Re-apply the last undone drag; returns it (None if there was none)."""
        if not self._redo:
            return None
        g = self._redo.pop()
        self.drags.append(g)
        return g

    # --------------------------------------------------------------- lookup
    def lookup_dr(self, x: mi.Point3f, surface: Surface) -> mi.Point3f:
        """L(X) for Dr.Jit points: the hot path.

        One symbolic loop over the drags: a single kernel serves every vertex count, drag count
        and drag value, so neither moving nor adding a drag compiles anything.
        """
        if not self.drags:
            return mi.Point3f(x)
        buf = mi.Float(pack(self.drags))
        count = dr.opaque(mi.UInt32, len(self.drags))
        fn = lookup_sequential if self.mode == "sequential" else lookup_paper
        return fn(x, buf, count, surface)

    def lookup(self, points, surface: Surface | None = None) -> np.ndarray:
        """L(X) for ``(N, 3)`` object-space points; ``surface`` defaults to the unit sphere."""
        ensure_variant()
        surface = surface or Sphere()
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ShadeEditError(f"points must be an (N, 3) array, got shape {pts.shape}")
        if not np.isfinite(pts).all():
            raise ShadeEditError("points contain NaN or Inf")
        x = mi.Point3f(*pts.astype(np.float32).T)
        return np.array(self.lookup_dr(x, surface), dtype=np.float32).T.reshape(-1, 3)

    # ----------------------------------------------------------------- files
    def to_dict(self) -> dict:
        return {
            "version": EDIT_FILE_VERSION,
            "mode": self.mode,
            "edits": [g.to_dict() for g in self.drags],
        }

    @classmethod
    def from_dict(cls, d) -> Edits:
        if not isinstance(d, dict):
            raise ShadeEditError("edit file must hold a JSON object")
        if d.get("version") != EDIT_FILE_VERSION:
            raise ShadeEditError(
                f"unsupported edit file version {d.get('version')!r} (expected {EDIT_FILE_VERSION})"
            )
        unknown = set(d) - {"version", "mode", "edits"}
        if unknown:
            raise ShadeEditError(f"unknown edit file field(s): {', '.join(sorted(unknown))}")
        edits = d.get("edits", [])
        if not isinstance(edits, list):
            raise ShadeEditError("\"edits\" must be a list")
        return cls([Drag.from_dict(g) for g in edits], d.get("mode", "sequential"))

    def save(self, path: str | os.PathLike) -> None:
        """Write the edit file atomically (an existing file is replaced only on success)."""
        text = json.dumps(self.to_dict(), indent=2) + "\n"
        with atomic_output(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
            f.write(text)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Edits:
        """Read an edit file.

        Raises
        ------
        ShadeEditError
            If the file is missing, is not JSON, or does not follow the schema.
        """
        try:
            with open(path, encoding="utf-8") as f:
                data = json.load(f)
        except FileNotFoundError:
            raise ShadeEditError(f"edit file not found: {path}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ShadeEditError(f"edit file {path} is not valid JSON: {e}") from None
        except OSError as e:
            raise ShadeEditError(f"cannot read edit file {path}: {e.strerror}") from None
        try:
            return cls.from_dict(data)
        except ShadeEditError as e:
            raise ShadeEditError(f"{path}: {e}") from None


def load_edits(path: str | os.PathLike) -> Edits:
    """Read an edit file (see :meth:`Edits.load`)."""
    return Edits.load(path)
