"""What a solve found and how well: the edits, the loss history, and what is left unmatched.

:class:`Result` is what :func:`~.solver.solve` returns. Besides the edits it keeps, per view,
the target, the render before and after (:class:`ViewReport`), so that it can say what the
solve could not match (:attr:`Result.notes`: a shading edit moves the shading that is there;
it cannot add light that is not) and draw it (:meth:`Result.write_residual`). The loss plot
(:meth:`Result.plot`) uses matplotlib, the ``plot`` extra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import mitsuba as mi
import numpy as np

from ..edits import Edit
from ..errors import ShadeEditError

#: Install hint for the loss plot's optional dependency.
PLOT_EXTRA = 'pip install "mi_shadeedit[plot]" (in a clone: pip install ".[plot]")'


@dataclass
class ViewReport:
    """One view of a solve: what it wanted, and the render before and after."""

    kind: str  # "image" or "strokes"
    weights: np.ndarray  # (H, W) the pixels that count
    want: np.ndarray  # (H, W, 3) the target (strokes: their value, broadcast)
    before: np.ndarray  # (H, W, 3) the render when the solve started
    after: np.ndarray  # (H, W, 3) the render with the solved edits

    @property
    def residual(self) -> np.ndarray:
        """``want - after`` on the pixels that count, ``(H, W, 3)``: positive where the
        target is brighter than the result."""
        return self.weights[..., None] * (self.want - self.after)

    @property
    def matched(self) -> float:
        """The fraction of the squared difference at the start that the solve removed."""
        w = self.weights[..., None]
        start = float(np.sum(w * (self.want - self.before) ** 2))
        end = float(np.sum(w * (self.want - self.after) ** 2))
        return 1.0 if start == 0 else 1.0 - end / start


@dataclass
class Result:
    """What :func:`~.solver.solve` found.

    Attributes
    ----------
    edits
        The solved edits, oldest first (also pushed onto the session unless ``push=False``).
    shape
        The id of the shape they edit.
    start
        The edits the descent started from (the global step's choice, or ``start``).
    history
        The full-resolution (unblurred) loss at every iteration (with several kinds, each
        finalist's descent in turn).
    objective
        The loss each iteration minimised (blurred by its stage's sigma).
    sigmas
        The blur (pixels) of each iteration.
    tried
        Every edit the solve tried to add: ``kind``, loss ``before`` and ``after``, ``kept``
        or not, and its ``finalists``: each kind that descended every stage and its
        ``score`` (the unblurred loss at :data:`~.solver.SCORE_SPP` that chose among them;
        None where there was one).
    views
        Per target, the wanted look and the renders before and after (:class:`ViewReport`).
    notes
        What the solve could not match, in words.
    seconds
        Wall time of the solve.
    score
        The unblurred loss of the solved edits at the solve's scoring samples per pixel
        (:data:`~.solver.SCORE_SPP`), which chose among the descents.
    descents
        Each run of the schedule, one per step size: its ``step`` (the factor on
        ``learning_rate``: 1.0, 0.5), ``score``, number of ``edits`` and whether it was
        ``kept`` (the lowest score, a later step only if lower by
        :data:`~.solver.SCORE_MARGIN`).
    """

    edits: list[Edit]
    shape: str
    start: list[Edit] = field(default_factory=list)
    history: list[float] = field(default_factory=list)
    objective: list[float] = field(default_factory=list)
    sigmas: list[float] = field(default_factory=list)
    tried: list[dict] = field(default_factory=list)
    views: list[ViewReport] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0
    score: float = math.inf
    descents: list[dict] = field(default_factory=list)

    def plot(self, path: str | Path, size: tuple[int, int] = (480, 240)) -> Path:
        """Write the loss history as a PNG (matplotlib, the ``plot`` extra): log loss per
        iteration, the full-resolution loss and each stage's blurred objective, with the
        stage boundaries."""
        return write_loss_plot(path, self.history, self.objective, self.sigmas, size)

    def write_residual(self, path: str | Path, view: int = 0) -> Path:
        """Write one view's target, result and residual side by side as a PNG.

        The residual panel is grey where the result matches, red where the target is
        brighter (light the edit could not bring there), blue where it is darker; full
        colour at the largest difference of the view.
        """
        check_folder(path, "residual picture")
        if not 0 <= int(view) < len(self.views):
            raise ShadeEditError(f"view must be 0 to {len(self.views) - 1}, got {view!r}")
        r = self.views[int(view)]
        return _write_png(path, residual_picture(r))


def residual_picture(r: ViewReport) -> np.ndarray:
    """``(H, 3W + 2, 3)`` uint8: target | result | signed residual (see
    :meth:`Result.write_residual`)."""
    def srgb(img):
        return np.clip(np.where(img <= 0.0031308, 12.92 * img,
                                1.055 * np.power(np.maximum(img, 0), 1 / 2.4) - 0.055), 0, 1)

    res = r.residual.mean(axis=2)
    top = max(float(np.abs(res).max()), 1e-12)
    t = np.clip(res / top, -1, 1)[..., None]
    grey = np.full(res.shape + (3,), 0.5)
    red, blue = np.array([1.0, 0.1, 0.1]), np.array([0.1, 0.3, 1.0])
    picture = np.where(t > 0, grey + t * (red - grey), grey - t * (blue - grey))
    picture = np.where(r.weights[..., None] > 0, picture, 1.0)
    gap = np.ones((res.shape[0], 1, 3))
    panels = [srgb(r.want * (r.weights[..., None] > 0)), gap, srgb(r.after), gap, picture]
    return (np.concatenate(panels, axis=1) * 255 + 0.5).astype(np.uint8)


def notes(views: list[ViewReport]) -> list[str]:
    """What the solve could not match, per view, in words."""
    out = []
    for i, r in enumerate(views):
        if r.kind != "image":
            continue
        on = r.weights > 0
        want, before = r.want.mean(axis=2), r.before.mean(axis=2)
        residual = r.residual.mean(axis=2)
        peak = float(before[on].max()) if on.any() else 0.0
        brighter = on & (want > 1.05 * peak + 1e-6)
        if brighter.any():
            out.append(
                f"view {i}: {int(brighter.sum())} pixels of the target are brighter than any"
                f" the object shows ({float(want[brighter].max()):.3g} > {peak:.3g}): a shading"
                " edit moves the shading that is there; it cannot add light")
        left = 1.0 - r.matched
        # Where the start already matched (to the renders' noise) nothing is "left".
        start_error = float(np.sqrt(np.mean((r.want - r.before)[on] ** 2))) if on.any() else 0
        matched_at_start = start_error <= 0.01 * max(float(want[on].max()), 1e-12)
        if left > 0.05 and not matched_at_start:
            y, x = np.unravel_index(int(np.argmax(np.abs(residual))), residual.shape)
            out.append(f"view {i}: {100 * left:.0f}% of the difference is left; the largest"
                       f" at pixel ({x}, {y}), where the target is"
                       f" {'brighter' if residual[y, x] > 0 else 'darker'}")
    return out


def check_folder(path, what: str, suffix: str = ".png") -> Path:
    """``path`` as a Path whose folder exists and whose name ends in ``suffix`` (checked
    before any work is done)."""
    if not isinstance(path, str | Path):
        raise ShadeEditError(f"{what} path must be a str or Path, got {type(path).__name__}")
    path = Path(path)
    if path.suffix.lower() != suffix and not path.is_dir():
        raise ShadeEditError(f"{what} path {str(path)!r} must end in {suffix}")
    if path.is_dir():
        raise ShadeEditError(f"{what} path {str(path)!r} is a folder; give a file name")
    if not path.parent.is_dir():
        raise ShadeEditError(f"{what} folder {str(path.parent)!r} does not exist")
    return path


def check_plotting() -> None:
    """Raise a :class:`ShadeEditError` with the install hint when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ShadeEditError(f"the loss plot needs matplotlib: {PLOT_EXTRA}") from None


def write_loss_plot(path, history, objective=(), sigmas=(), size=(480, 240)) -> Path:
    """A PNG of the loss against iteration (see :meth:`Result.plot`), drawn by matplotlib."""
    path = check_folder(path, "plot")
    check_plotting()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w, h = (int(v) for v in size)
    dpi = 100
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for i in range(1, len(sigmas)):
        if sigmas[i] != sigmas[i - 1]:
            ax.axvline(i, color="0.8", lw=0.8)
    for curve, label in ((history, "loss"), (objective, "blurred objective")):
        c = np.asarray(curve, np.float64)
        if len(c) and (c > 0).any():
            ax.plot(np.where(c > 0, c, np.nan), lw=1.2, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(str(path), dpi=dpi)
    return path


def _write_png(path, pixels: np.ndarray) -> Path:
    path = Path(path)
    mi.Bitmap(np.ascontiguousarray(pixels)).write(str(path))
    return path
