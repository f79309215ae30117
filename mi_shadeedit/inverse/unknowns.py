r"""The edit kinds a solve can find, each as a few real parameters.

An :class:`Unknown` is one edit being solved: a parameter vector :math:`\theta`, the edit it
makes (:meth:`Unknown.make`), finite-difference steps and Adam step sizes per parameter, and
where a new one may begin (:meth:`Unknown.guesses`, from the :class:`~.residual.Residual`).
Points move in a 2D tangent chart of the surface, :math:`\mathrm{proj}(P_0 + u t_1 + v t_2)`,
so every step stays on the surface; radii and scale factors move as logarithms.

The solver knows nothing of the kinds: a new edit kind becomes solvable by subclassing
:class:`Unknown` and decorating it with :func:`solvable`.

=========  =====================================  ==========================================
kind       parameters                             where it begins
=========  =====================================  ==========================================
drag       u_A, v_A, u_B, v_B, log r              B on a peak of the residual, A where the
                                                  render shows what B wants
scale      u_C, v_C, log s, log r                 C on the current highlight, s 0.6 to 1.6
rotate     u_C, v_C, theta (radians), log r       C on the current highlight, +-20, +-40 deg
=========  =====================================  ==========================================
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ..edits import DEFAULT_RADIUS_FACTOR, Drag, Edit, Rotate, Scale

#: Radii a new drag tries, as multiples of its length |A - B| (the editor's is the last).
RADIUS_FACTORS = (1.25, 2.0, DEFAULT_RADIUS_FACTOR)
#: Radii a new operator tries, as fractions of the surface size (the editor's is 0.5).
OPERATOR_RADII = (0.25, 0.5)
#: Factors a new scale tries, and angles (degrees) a new rotate tries.
SCALE_FACTORS = (0.6, 0.8, 1.25, 1.6)
ANGLES = (-40.0, -20.0, 20.0, 40.0)
#: Smallest and largest radius of a solve, as multiples of the surface size.
RADII = (0.02, 4.0)
#: Adam's step size (before the stage's shrink and the decay within it): of the surface size
#: for chart coordinates; of logs and angles (radians).
POINT_RATE = 0.03
RATE = 0.05
#: Finite-difference step: of the surface size for chart coordinates; of logs and angles.
FD_STEP = 1e-3

#: The solvable kinds by name (:func:`solvable`).
SOLVABLE: dict[str, type[Unknown]] = {}


def solvable(cls: type[Unknown]) -> type[Unknown]:
    """Register an :class:`Unknown` subclass under its ``kind``."""
    SOLVABLE[cls.kind] = cls
    return cls


class Chart:
    """A surface point moved in a 2D tangent chart: ``proj(p0 + u t1 + v t2)``."""

    def __init__(self, surface, point):
        self.surface = surface
        sp = surface.project(np.asarray(point, np.float64).reshape(1, 3))
        self.p0 = sp.p[0]
        n = surface.normal(sp)[0]
        helper = np.eye(3)[int(np.argmin(np.abs(n)))]
        self.t1 = np.cross(n, helper)
        self.t1 /= np.linalg.norm(self.t1)
        self.t2 = np.cross(n, self.t1)

    def point(self, u: float, v: float) -> tuple[float, float, float]:
        return tuple(self.surface.project_np((self.p0 + u * self.t1 + v * self.t2)[None])[0])


class Unknown:
    """One edit being solved: charts at its points and the parameters that move them.

    Subclasses set ``kind`` and ``names`` and define :meth:`_charts`, :meth:`_theta`,
    :meth:`make` and :meth:`guesses` (and may define :meth:`neutral`); :meth:`rates` and
    :meth:`steps` give, per parameter, Adam's step size and the finite-difference step.
    """

    kind: ClassVar[str]
    #: Parameter names: ``u``/``v`` chart coordinates, ``log_*`` logarithms, ``angle``.
    names: ClassVar[tuple[str, ...]]

    def __init__(self, surface, edit: Edit):
        self.surface = surface
        self.kernel, self.distance = edit.kernel, edit.distance
        self.charts = self._charts(edit)
        self.theta0 = self._theta(edit)

    @property
    def size(self) -> int:
        return len(self.names)

    def recentred(self, theta: np.ndarray) -> Unknown:
        """The same edit with charts at its current points (its chart coordinates 0)."""
        return type(self)(self.surface, self.make(theta))

    def rates(self) -> np.ndarray:
        """Adam's step size per parameter: :data:`POINT_RATE` of the surface size in the
        charts, :data:`RATE` else."""
        return np.array([POINT_RATE * self.surface.size if n[0] in "uv" else RATE
                         for n in self.names])

    def steps(self) -> np.ndarray:
        return np.array([FD_STEP * self.surface.size if n[0] in "uv" else FD_STEP
                         for n in self.names])

    def clamp(self, theta: np.ndarray) -> np.ndarray:
        """Keep the radius within :data:`RADII` of the surface size."""
        theta = theta.copy()
        i = self.names.index("log_r")
        lo, hi = (math.log(f * self.surface.size) for f in RADII)
        theta[i] = min(max(theta[i], lo), hi)
        return theta

    def reach(self, edit: Edit) -> tuple[np.ndarray, float, float]:
        """(centre, radius, how far it may move a point) of ``edit``, in space."""
        return np.asarray(edit.center), float(edit.radius), float(edit.radius)

    # ---------------------------------------------------------------- per kind
    def _charts(self, edit: Edit) -> list[Chart]:
        raise NotImplementedError

    def _theta(self, edit: Edit) -> np.ndarray:
        raise NotImplementedError

    def make(self, theta: np.ndarray) -> Edit:
        """The edit at parameters ``theta``."""
        raise NotImplementedError

    @classmethod
    def guesses(cls, residual, kernel: str) -> list[Edit]:
        """Edits this kind would begin with, from the residual (each costs one render)."""
        raise NotImplementedError

    @classmethod
    def neutral(cls, edit: Edit) -> Edit | None:
        """``edit`` with no effect, where it is, for a descent that begins from the edits
        below it (optional: None, the default, when the kind has none)."""
        return None


@solvable
class DragUnknown(Unknown):
    """A drag: A and B in charts, and log r."""

    kind = "drag"
    names = ("u_A", "v_A", "u_B", "v_B", "log_r")

    def _charts(self, edit):
        return [Chart(self.surface, edit.source), Chart(self.surface, edit.target)]

    def _theta(self, edit):
        return np.array([0, 0, 0, 0, math.log(edit.radius)])

    def make(self, theta):
        ua, va, ub, vb, log_r = theta
        a, b = self.charts
        return Drag(a.point(ua, va), b.point(ub, vb), self.kernel, float(math.exp(log_r)),
                    self.distance)

    def reach(self, edit):
        move = float(np.linalg.norm(edit.move))
        return np.asarray(edit.target), float(edit.radius), 2 * move

    @classmethod
    def neutral(cls, edit):
        return Drag(edit.target, edit.target, edit.kernel, edit.radius, edit.distance)

    @classmethod
    def guesses(cls, residual, kernel):
        """B on the two strongest peaks of the residual of the view with the most to gain
        (brighter first), A where the render shows what B wants (ties: nearest B), and the
        radius each of :data:`RADIUS_FACTORS` times |A - B|."""
        out = []
        vi = residual.ranked()[0]
        r, fine = residual.views[vi], residual.fine[vi]
        spacing = r.size / 8
        brighter = r.delta.max() >= -0.5 * r.delta.min()
        size = residual.surface_size
        for b_px in r.peaks(r.delta if brighter else -r.delta, 2, spacing):
            # A: where the render shows what B wants, seen sharp (a small highlight blurs
            # away), and where its highlight is, if B should be brighter.
            sources = [fine.matching(float(fine.want[b_px[1], b_px[0]]), b_px)]
            if brighter:
                sources.append(fine.highlight)
            b = residual.pick(vi, b_px)
            for a_px in dict.fromkeys(sources):
                a = residual.pick(vi, a_px)
                if a is None or b is None:
                    continue
                length = float(np.linalg.norm(np.subtract(a, b)))
                for f in RADIUS_FACTORS:
                    radius = float(np.clip(f * length, 0.1 * size, 3 * size))
                    out.append(Drag(tuple(a), tuple(b), kernel, radius))
        return out


class _OperatorUnknown(Unknown):
    """An operator about a centre C in a chart: ``(u_C, v_C, value, log r)``.

    Subclasses name the record (``edit_type``), the field its value is (``field``), the map
    between that field and its parameter (:meth:`to_value`, :meth:`to_parameter`) and the
    values a new one tries (``tries``).
    """

    edit_type: ClassVar[type]
    field: ClassVar[str]
    tries: ClassVar[tuple[float, ...]]

    def _charts(self, edit):
        return [Chart(self.surface, edit.center)]

    def _theta(self, edit):
        return np.array([0, 0, self.to_parameter(getattr(edit, self.field)),
                         math.log(edit.radius)])

    def make(self, theta):
        uc, vc, value, log_r = theta
        return self.edit_type(self.charts[0].point(uc, vc), self.to_value(value),
                              float(math.exp(log_r)), self.kernel, self.distance)

    def reach(self, edit):
        return np.asarray(edit.center), float(edit.radius), float(edit.max_step())

    @classmethod
    def neutral(cls, edit):
        # Parameter 0 is the identity: log s = 0 (s = 1), angle 0.
        return cls.edit_type(edit.center, cls.to_value(0.0), edit.radius, edit.kernel,
                             edit.distance)

    @classmethod
    def guesses(cls, residual, kernel):
        """C on the current highlight of the view with the most to gain; each of ``tries``
        with each of :data:`OPERATOR_RADII`."""
        vi = residual.ranked()[0]
        c = residual.pick(vi, residual.views[vi].highlight)
        if c is None:
            return []
        size = residual.surface_size
        return [cls.edit_type(tuple(c), v, f * size, kernel) for v in cls.tries
                for f in OPERATOR_RADII]

    @staticmethod
    def to_parameter(value: float) -> float:
        raise NotImplementedError

    @staticmethod
    def to_value(parameter: float) -> float:
        raise NotImplementedError


@solvable
class ScaleUnknown(_OperatorUnknown):
    """Scale: C in a chart, log s and log r."""

    kind = "scale"
    names = ("u_C", "v_C", "log_s", "log_r")
    edit_type, field, tries = Scale, "factor", SCALE_FACTORS

    @staticmethod
    def to_parameter(value):
        return math.log(value)

    @staticmethod
    def to_value(parameter):
        return float(math.exp(min(max(parameter, -5.0), 5.0)))


@solvable
class RotateUnknown(_OperatorUnknown):
    """Rotate: C in a chart, the angle (radians) and log r."""

    kind = "rotate"
    names = ("u_C", "v_C", "angle", "log_r")
    edit_type, field, tries = Rotate, "angle", ANGLES

    @staticmethod
    def to_parameter(value):
        return math.radians(value)

    @staticmethod
    def to_value(parameter):
        return float(np.clip(math.degrees(parameter), -180, 180))


def unknown(surface, edit: Edit) -> Unknown:
    """The :class:`Unknown` of ``edit``'s kind, starting at ``edit``."""
    for cls in SOLVABLE.values():
        if cls.kind == edit.type:
            return cls(surface, edit)
    raise KeyError(edit.type)
