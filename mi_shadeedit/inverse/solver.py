r"""The solver: gradient descent on the edits' parameters through ``mi.render``.

Each step renders every view once with gradients enabled on what the renderer reads of the
edit (:mod:`.problem`), computes each view's loss and its image gradient on the host
(:meth:`.targets.View.loss`), back-propagates ``dr.sum(image * dL_dimage)`` through the
render, and chains to the edits' parameters. With the scene's ``direct`` integrator (the
default where the scene has it) the integrator's own ``render`` is traced by Dr.Jit, so the
gradient is exactly that of the image just rendered ("correlated"); ``mi.render`` itself
re-renders its adjoint pass with a decorrelated seed (unbiased; the path for ``mi.ad``
integrators such as ``prb``).

The schedule, per edit added (each choice measured in ``BENCHMARKS.md``):

1. **Global step.** Every solvable kind asked for proposes a few edits from the residual
   (:meth:`.unknowns.Unknown.guesses`: a drag's B on the residual's peaks, A where the render
   shows what B wants, three radii; operators on the current highlight); each is scored by
   one render at the coarsest blur.
2. **Several starts.** The best proposal of each kind, and the next best up to ``starts``,
   each descend through the coarsest stage; the lowest of each kind goes on.
3. **Coarse to fine.** Stages of Gaussian-blurred losses, ``sigmas`` pixels down to 0 (a
   highlight that must travel gives no gradient where it is not; blurred, it does), with
   Adam, steps decaying within each stage, one render seed per stage, charts re-centred at
   each stage. All the solved edits move together. With several kinds, each kind's start
   that the coarsest stage left within :data:`FINALIST_RATIO` of the best descends every
   stage, and the one that scores best (:data:`SCORE_SPP`) stays: after a blurred stage a
   scale and a turn of the same highlight look alike, and the coarse choice was wrong in
   two of three render seeds of the figure's three-edit stack (BENCHMARKS.md).
   Where that ends worse than the edits below it without the new one, the new one begins
   again as its kind's neutral edit (:meth:`.unknowns.Unknown.neutral`) and descends the
   finer stages; the best of the two (or the neutral edit itself) stays, so an added edit
   never makes the match worse.
4. **How many.** With ``edits=None`` edits are added while each removes at least
   :data:`MIN_GAIN` of the loss (up to :data:`MAX_AUTO`); an edit that does not is dropped.
5. **Polish.** With more than one edit, all of them descend once more through the two
   finest stages; then (image targets) a few Levenberg-Marquardt steps on the unblurred
   loss, with the Jacobian of the renders by forward differences at one seed. Adam's steps
   are as long whatever the gradient, so it circles the answer; a Gauss-Newton step is
   sized by the curvature (the two-edit stacks on the coarse meshes: 39.9 -> 61.7 dB).
6. **Two step sizes.** All of the above runs once per step size of :data:`STEP_SCALES`
   (Adam's full steps and half), and the edits that match best at :data:`SCORE_SPP` are
   kept: long steps carry a highlight far, short ones keep what the edits below found.

Mitsuba's analytic ``sphere`` differentiates through the BSDF's lookup loop only in Dr.Jit's
evaluated mode, so the solve turns the symbolic loops, conditionals and calls off while it
runs (and back on after), and renders correlated.
"""

from __future__ import annotations

import math
import numbers
import time
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from ..edits import Edit
from ..errors import ShadeEditError
from ..values import MAX_SPP, number
from .problem import EVALUATED, Problem, SphereProblem, problem
from .report import Result, ViewReport, check_folder, check_plotting, notes
from .residual import Residual
from .targets import Strokes, Target, View, fill_defaults, prepare_all
from .unknowns import SOLVABLE

#: Levenberg-Marquardt steps after the descent (0: none), and their finite-difference step
#: (times the parameters' own, :meth:`.unknowns.Unknown.steps`).
POLISH_STEPS = 4
POLISH_FD = 3.0

#: The whole schedule runs once per step size (times ``learning_rate``), and the result that
#: matches best at :data:`SCORE_SPP` samples per pixel (seed :data:`SCORE_SEED`) is kept:
#: the best step differs from case to case (BENCHMARKS.md: the figure's three-edit stack
#: 38.2 -> 47.9 dB with half steps, its two-edit stack 51.8 -> 36.9).
STEP_SCALES = (1.0, 0.5)
SCORE_SPP = 16
SCORE_SEED = 104729
#: A later step size is kept only if it scores this fraction lower than the one before:
#: two descents that end at one answer score a few millionths apart, and which of them is
#: lower varies from run to run with the order of Dr.Jit's parallel sums.
SCORE_MARGIN = 0.01
#: Of an added edit's starts, the best of each kind (up to this many kinds) descends every
#: stage, and the one that scores best stays ...
FINALISTS = 3
#: ... unless its first stage ended this many times higher than the best kind's (a first
#: drag: the operators' ended 6-8x higher on the figure).
FINALIST_RATIO = 3.0
#: Default blur schedule, in pixels at 64 pixels across (scaled with the resolution).
SIGMAS = (6.0, 3.0, 1.5, 0.0)
#: Largest blur of a stage, in pixels at 64 pixels across.
MAX_SIGMA = 16.0
#: With ``edits=None``: most edits added, and the least fraction of the loss each must remove.
MAX_AUTO = 4
MIN_GAIN = 0.05
#: With ``edits=None``: stop once every view matches to this PSNR (dB).
GOOD_ENOUGH_DB = 50.0


class Adam:
    """Adam on a numpy parameter vector, with a per-step scale (the decay)."""

    def __init__(self, lr: np.ndarray, b1: float = 0.9, b2: float = 0.999):
        self.lr, self.b1, self.b2 = lr, b1, b2
        self.m = np.zeros_like(lr)
        self.v = np.zeros_like(lr)
        self.t = 0

    def step(self, grad: np.ndarray, scale: float = 1.0) -> np.ndarray:
        self.t += 1
        self.m = self.b1 * self.m + (1 - self.b1) * grad
        self.v = self.b2 * self.v + (1 - self.b2) * grad**2
        m = self.m / (1 - self.b1**self.t)
        v = self.v / (1 - self.b2**self.t)
        return -scale * self.lr * m / (np.sqrt(v) + 1e-12)


class Renderer:
    """The views' renders, lights and losses; gradients through Dr.Jit."""

    def __init__(self, session, editable, views: list[View], spp: int, seed: int,
                 integrator, correlated, light_key):
        self.session, self.editable, self.views = session, editable, views
        self.params = session.params
        self.spp, self.seed = spp, seed
        self.analytic = not hasattr(editable, "field")
        self.integrator = self._integrator(integrator)
        # By name: Mitsuba's Python integrators load from two module paths (mitsuba.ad and
        # mitsuba.python.ad), each with its own ADIntegrator class.
        ad = any(c.__name__ in ("ADIntegrator", "CppADIntegrator")
                 for c in type(self.integrator).__mro__)
        if (correlated or self.analytic) and ad:
            why = "an analytic shape needs" if self.analytic else "correlated gradients need"
            raise ShadeEditError(f"{why} a non-AD integrator (e.g. direct):"
                                 f" {self.integrator.class_name()} differentiates in mi.render")
        if self.analytic and correlated is False:
            raise ShadeEditError("an analytic shape needs correlated gradients")
        self.correlated = (not ad) if correlated is None else bool(correlated)
        self.light_key = light_key
        self._light_changed = False
        if light_key is not None:
            m = self.params[light_key].matrix
            self._own_light = np.array(m, np.float64).reshape(4, 4).astype(np.float32)

    def _integrator(self, integrator):
        if integrator is not None:
            return integrator
        own = self.session.integrator
        if own.class_name() == "DirectIntegrator":
            return own
        from ..loading import load_dict

        # An analytic shape differentiates through a traced (correlated) render only.
        return load_dict({"type": "direct" if self.analytic else "prb"})

    def use_light(self, direction) -> None:
        """Light the scene from ``direction`` (None: the scene's own light)."""
        if direction is None:
            if self._light_changed:
                self.params[self.light_key] = mi.ScalarTransform4f(self._own_light)
                self.params.update()
                self._light_changed = False
            return
        d = np.asarray(direction, np.float64)
        d = d / np.linalg.norm(d)
        up = np.eye(3)[int(np.argmin(np.abs(d)))]
        self.params[self.light_key] = mi.ScalarTransform4f().look_at(
            origin=[0, 0, 0], target=d.tolist(), up=up.tolist())
        self.params.update()
        self._light_changed = True

    def render(self, view: View, seed: int):
        """The view's image, attached to the AD graph where the edit data has gradients."""
        if self.correlated:
            return self.integrator.render(self.session.scene, view.sensor, seed=seed,
                                          spp=self.spp, develop=True, evaluate=False)
        return mi.render(self.session.scene, self.params, sensor=view.sensor, spp=self.spp,
                         seed=seed, integrator=self.integrator)

    def render_all(self, problem: Problem, seed: int | None = None) -> list[np.ndarray]:
        """Plain renders of every view (no gradients), ``(H, W, 3)`` float64."""
        problem.apply(grad=False)
        out = []
        for view in self.views:
            self.use_light(view.light)
            out.append(np.array(self.render(view, self.seed if seed is None else seed),
                                np.float64)[..., :3])
            self.use_light(None)
        return out

    def losses(self, images, sigma: float) -> float:
        return sum(v.loss(img, sigma)[0] for v, img in zip(self.views, images, strict=True))

    def score(self, problem: Problem) -> float:
        """The unblurred loss at :data:`SCORE_SPP` samples per pixel, one fixed seed."""
        spp, self.spp = self.spp, max(self.spp, SCORE_SPP)
        try:
            return self.losses(self.render_all(problem, SCORE_SEED), 0.0)
        finally:
            self.spp = spp

    def gradient(self, problem: Problem, sigma: float, seed: int):
        """(objective, full-resolution loss, dL/dtheta) at the problem's parameters."""
        handle = problem.apply(grad=True)
        objective = fine = 0.0
        for view in self.views:
            self.use_light(view.light)
            image = self.render(view, seed)
            host = np.array(image, np.float64)
            rgb = host[..., :3]
            loss, g = view.loss(rgb, sigma)
            objective += loss
            fine += loss if sigma == 0 else view.loss(rgb, 0.0)[0]
            full = np.zeros_like(host)
            full[..., :3] = g
            dr.backward(dr.sum(image * mi.TensorXf(full.astype(np.float32)), axis=None))
            self.use_light(None)
        return objective, fine, problem.gradient(handle)

    def pick(self, index: int, pixel):
        """The object-space point of the shape under ``pixel`` of view ``index`` (or None)."""
        try:
            hit = self.session.pick(*pixel, sensor=self.views[index].sensor,
                                    shape=self.editable.id, nearest=True)
        except ShadeEditError:
            return None
        return None if hit is None else np.asarray(hit.point)


def light_key(params) -> str | None:
    """The parameter key of the scene's directional emitter's transform, if any."""
    for key in params.keys():
        if key.endswith(".to_world"):
            node = params.properties[key][2]
            if isinstance(node, mi.Emitter) and node.class_name() == "DirectionalEmitter":
                return key
    return None


# ---------------------------------------------------------------------- arguments
def _integer(value, name: str, lo: int, hi: int) -> int:
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ShadeEditError(f"{name} must be an integer {lo} to {hi}, got {value!r}")
    return int(number(value, name, lo=lo, hi=hi, integer=True))


def _flag(value, name: str, none: bool = False) -> bool | None:
    if value is None and none:
        return None
    if not isinstance(value, bool | np.bool_):
        raise ShadeEditError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _sigmas(value, resolution: int, start: bool) -> list[float]:
    if value is None:
        value = SIGMAS
    if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
        raise ShadeEditError(f"sigmas must be a sequence of blurs in pixels, got {value!r}")
    value = list(value)
    if not 1 <= len(value) <= 16:
        raise ShadeEditError(f"sigmas must have 1 to 16 stages, got {len(value)}")
    out = [number(s, "sigmas entry (pixels at 64 across)", lo=0, hi=MAX_SIGMA) for s in value]
    if not start and out[0] == 0:
        raise ShadeEditError(
            "sigmas must begin with a blur > 0 (the coarsest stage: a highlight that must"
            f" travel gives no gradient where it is not), e.g. {SIGMAS}; 0 alone refines a start")
    return [s * resolution / 64 for s in out]


def _kinds(value) -> tuple[str, ...]:
    if isinstance(value, str):
        value = (value,)
    if not hasattr(value, "__iter__"):
        raise ShadeEditError(f"kinds must be names of edit kinds, got {value!r}")
    value = tuple(value)
    if not value:
        raise ShadeEditError("kinds must name at least one edit kind")
    for k in value:
        if not isinstance(k, str) or k not in SOLVABLE:
            raise ShadeEditError(f"kinds: {k!r} is not solvable; choose from {sorted(SOLVABLE)}")
    return tuple(dict.fromkeys(value))  # each kind once (a repeat would only cost time)


def _start(value, editable) -> list[Edit]:
    if value is None:
        return []
    if isinstance(value, Edit) or isinstance(value, str | bytes | dict) \
            or not hasattr(value, "__iter__"):
        raise ShadeEditError(f"start must be a list of edits, got {type(value).__name__}")
    value = list(value)
    if not 1 <= len(value) <= 16:
        raise ShadeEditError(f"start must hold 1 to 16 edits, got {len(value)}")
    out = []
    for i, e in enumerate(value):
        if not isinstance(e, Edit):
            raise ShadeEditError(f"start[{i}] must be an edit (e.g. a Drag), got {e!r}")
        if e.type not in SOLVABLE:
            raise ShadeEditError(f"start[{i}]: a {e.type} is not solvable;"
                                 f" choose from {sorted(SOLVABLE)}")
        out.append(editable.snap(e))
    return out


def _count(edits, drags, start) -> int | None:
    if drags is not None and edits is not None:
        raise ShadeEditError("give edits or drags (its older name), not both")
    value = edits if drags is None else drags
    if start:
        if value is not None and _integer(value, "edits", 1, 16) != len(start):
            raise ShadeEditError(f"edits={value} but start holds {len(start)} edits")
        return len(start)
    return None if value is None else _integer(value, "edits", 1, 16)


# ------------------------------------------------------------------------- solve
def solve(
    session,
    targets: list[Target | Strokes],
    shape: str | None = None,
    edits: int | None = None,
    kinds: tuple[str, ...] | str = ("drag",),
    iterations: int = 24,
    spp: int = 2,
    sigmas: tuple[float, ...] | None = None,
    start: list[Edit] | None = None,
    starts: int = 2,
    polish: int = POLISH_STEPS,
    learning_rate: float = 1.0,
    integrator: mi.Integrator | None = None,
    correlated: bool | None = None,
    push: bool = True,
    progress: bool = True,
    plot: str | Path | None = None,
    seed: int = 0,
    drags: int | None = None,
    **unexpected,
) -> Result:
    """Solve for edits whose render matches ``targets``; push them onto the session.

    Parameters
    ----------
    session
        The :class:`~mi_shadeedit.session.Session`; its current edits stay and the solved
        ones go on top of them.
    targets
        A list of :class:`Target` images and/or :class:`Strokes`, from any cameras.
    shape
        The editable shape (a mesh, or Mitsuba's analytic sphere; default: the session's
        default shape).
    edits
        How many edits to solve for (1 to 16), added one at a time; None: as many as help
        (see :data:`MIN_GAIN`, :data:`MAX_AUTO`).
    kinds
        The edit kinds a new edit may be (``"drag"``, ``"scale"``, ``"rotate"``: any
        registered in :data:`~.unknowns.SOLVABLE`; one named twice counts once); each
        added edit is the kind that matches best.
    iterations
        Gradient steps per added edit, split evenly over the blur stages.
    spp
        Samples per pixel of each render in the solve (one seed per stage).
    sigmas
        Blur of each stage in pixels at 64 pixels across (0 to 16), coarse to fine (default
        :data:`SIGMAS`); scaled with the targets' resolution.
    start
        Initial edits (e.g. rough ones made by hand) instead of the residual's guesses; then
        the count is theirs.
    starts
        How many of the global step's best proposals descend through the first stage
        (1 to 16; the best of each kind always does).
    polish
        Levenberg-Marquardt steps after the descent (0 to 100; 0: none), on image targets:
        each renders the views once per parameter of the solved edits.
    learning_rate
        Multiplies the default Adam step sizes (3% of the surface size for points, 0.05
        for logarithms and angles).
    integrator
        Integrator of the solve's renders (default: the scene's if it is ``direct``, else
        ``prb``).
    correlated
        Differentiate the very image each step rendered (the integrator's ``render`` traced
        by Dr.Jit). False: ``mi.render``'s adjoint pass, which re-renders with a
        decorrelated seed. Default: True for integrators that are not ``mi.ad`` ones.
    push
        Push the solved edits onto the session (one undo step each), once the solve has
        finished with a finite result.
    progress
        Show a tqdm progress bar with the loss.
    plot
        Write the loss plot (PNG, matplotlib: the ``plot`` extra) there.
    seed
        Base seed of the renders (0 to 2**32 - 1).
    drags
        The older name of ``edits``.

    Returns
    -------
    Result
        The edits, the loss history, the renders before and after, what is left unmatched.
    """
    t0 = time.perf_counter()
    if unexpected:
        raise ShadeEditError(f"solve got an unknown argument {next(iter(unexpected))!r}")
    from ..session import Session

    if not isinstance(session, Session):
        raise ShadeEditError(
            f"solve needs a Session (mi_shadeedit.Session), got {type(session).__name__}")
    editable = session.editable(shape)
    start = _start(start, editable)
    count = _count(edits, drags, start)
    kinds = _kinds(kinds)
    iterations = _integer(iterations, "iterations", 1, 100_000)
    spp = _integer(spp, "spp", 1, MAX_SPP)
    seed = _integer(seed, "seed", 0, 2**32 - 1)
    starts = _integer(starts, "starts", 1, 16)
    polish = _integer(polish, "polish", 0, 100)
    learning_rate = number(learning_rate, "learning_rate", lo=0, lo_open=True, hi=1e3)
    push = _flag(push, "push")
    progress = _flag(progress, "progress")
    correlated = _flag(correlated, "correlated", none=True)
    if integrator is not None and not isinstance(integrator, mi.Integrator):
        raise ShadeEditError(
            f"integrator must be a Mitsuba integrator, got {type(integrator).__name__}")
    if plot is not None:
        plot = check_folder(plot, "plot", ".png")
        check_plotting()
    key = light_key(session.params)
    views = prepare_all(session, targets, editable, key is not None)
    resolution = max(int(v.sensor.film().crop_size()[0]) for v in views)
    stages = _sigmas(sigmas, resolution, bool(start))
    renderer = Renderer(session, editable, views, spp, seed, integrator, correlated, key)
    result = _descents(session, editable, renderer, stages, iterations, starts,
                       learning_rate, progress, polish, count, kinds, start)
    final = [e for e in result.edits]
    # (No history: every view matched before any edit, edits=None.)
    if not all(np.isfinite(result.history)) or not (result.history or not result.tried):
        raise ShadeEditError("the solve did not reach a finite loss; nothing was pushed")
    if push:
        for e in final:
            session.edit(e, shape=editable.id)
    result.seconds = time.perf_counter() - t0
    if plot is not None:
        result.plot(plot)
    return result


def _per_stage(iterations: int, stages) -> list[int]:
    """Gradient steps of each stage: ``iterations`` split evenly."""
    return [iterations // len(stages) + (i < iterations % len(stages))
            for i in range(len(stages))]


def _descents(session, editable, renderer, stages, iterations, starts, learning_rate,
              progress, polish, count, kinds, start) -> Result:
    """The whole schedule once per step size of :data:`STEP_SCALES`; the result whose
    edits match best at :data:`SCORE_SPP` (the solve's own few samples per pixel tell two
    close answers apart badly), by :data:`SCORE_MARGIN`."""
    from tqdm import tqdm

    # At most: per edit, its starts' first stages and its finalists' other ones.
    per_stage = _per_stage(iterations, stages)
    per_edit = (max(starts, len(kinds)) * per_stage[0]
                + min(len(kinds), FINALISTS) * sum(per_stage[1:]))
    steps = (count or MAX_AUTO) * per_edit + sum(per_stage[-2:]) + polish
    bar = tqdm(total=steps * len(STEP_SCALES), desc="inverse edit", disable=not progress,
               leave=False, unit="it")
    results = []
    try:
        for scale in STEP_SCALES:
            results.append(_Solve(session, editable, renderer, stages, iterations, starts,
                                  learning_rate * scale, bar, polish).run(count, kinds, start))
        if bar.n < bar.total:  # the budget counted steps it did not need
            bar.update(bar.total - bar.n)
    finally:
        bar.close()
    best = results[0]
    for res in results[1:]:
        # A descent whose score is not finite (NaN compares false) never stays kept.
        if not np.isfinite(best.score) or res.score < (1 - SCORE_MARGIN) * best.score:
            best = res
    best.descents = [{"step": scale, "score": res.score, "edits": len(res.edits),
                      "kept": res is best} for scale, res in zip(STEP_SCALES, results,
                                                                  strict=True)]
    return best


class _Solve:
    """One solve's schedule at one step size (see the module docstring)."""

    def __init__(self, session, editable, renderer: Renderer, stages, iterations, starts,
                 learning_rate, bar, polish=POLISH_STEPS):
        self.session, self.editable, self.renderer = session, editable, renderer
        self.stages, self.starts, self.learning_rate = stages, starts, learning_rate
        self.per_stage = _per_stage(iterations, stages)
        self.iterations, self.bar, self.polish = iterations, bar, polish
        pixels = sum(float(v.coverage.sum()) for v in renderer.views)
        self.problem = problem(session, editable, pixels)
        self.result = Result([], editable.id)
        self.kernel = editable.edits.default_kernel
        self.finalists: list[dict] = []  # of the edit added last

    def run(self, count, kinds, start) -> Result:
        r, p = self.renderer, self.problem
        flags = EVALUATED if isinstance(p, SphereProblem) else ()
        saved = [(f, dr.flag(f)) for f in flags]
        try:
            for f in flags:
                dr.set_flag(f, False)
            images = before = r.render_all(p)
            fill_defaults(r.views, images)
            loss = r.losses(images, 0.0)
            for k in range(count or MAX_AUTO):
                if count is None and self._good_enough(images):
                    break
                kept = self._add(k, kinds, start[k] if start else None, images)
                images = r.render_all(p)
                new = r.losses(images, 0.0)
                if new > loss:
                    images, new = self._from_neutral(k, kept, images, new)
                self.result.tried.append({"kind": p.unknowns[-1].kind, "before": loss,
                                          "after": new, "kept": True,
                                          "finalists": self.finalists})
                if count is None and not new <= (1 - MIN_GAIN) * loss:
                    p.theta, p.unknowns = kept
                    self.result.tried[-1]["kept"] = False
                    images = r.render_all(p)
                    break
                loss = new
            if p.count > 1:
                # All the edits together once more, at the finer blurs (kept if better).
                added = (r.losses(images, 0.0), images, p.theta.copy(), list(p.unknowns))
                for stage in range(max(1, len(self.stages) - 2), len(self.stages)):
                    self._stage(p.count, stage)
                images = r.render_all(p)
                if r.losses(images, 0.0) > added[0]:
                    _, images, p.theta, p.unknowns = added
            # (None kept: with edits=None an edit that removed too little is dropped.)
            if self.polish and p.count and all(v.kind == "image" for v in r.views):
                images = self._polish()
            self.result.score = r.score(p)
            self.result.edits = [self.editable.snap(e) for e in p.edits()]
            self.result.views = [
                ViewReport(v.kind, np.asarray(v.weights, np.float64),
                           v.want if v.kind == "image"
                           else np.broadcast_to(v.value, b.shape).copy(), b, a)
                for v, b, a in zip(r.views, before, images, strict=True)]
            self.result.notes = notes(self.result.views)
            if not self.result.tried:
                self.result.notes.insert(0, f"every view already matches to {GOOD_ENOUGH_DB:g}"
                                            f" dB at {r.spp} spp: no edit was added")
            elif not self.result.edits:
                t = self.result.tried[-1]
                gain = 1 - t["after"] / t["before"] if t["before"] > 0 else 0.0
                did = (f"removed only {gain:.1%} of the difference" if gain > 0
                       else "did not lower the difference")
                self.result.notes.insert(0, f"no edit was added: the best {t['kind']} {did}"
                                            f" (edits=None adds one that removes"
                                            f" {MIN_GAIN:.0%}; edits=1 forces one)")
        finally:
            for f, value in saved:
                dr.set_flag(f, value)
            p.restore()
            r.use_light(None)
        return self.result

    def _good_enough(self, images) -> bool:
        from .images import psnr

        for v, img in zip(self.renderer.views, images, strict=True):
            if v.kind != "image":
                return False
            m = v.weights > 0
            if psnr(img, v.want, m) < GOOD_ENOUGH_DB:
                return False
        return True

    def _add(self, k: int, kinds, first: Edit | None, images):
        """Add the ``k``-th edit (global step, several starts, coarse to fine); return the
        problem's state before it, to drop it again."""
        p, r = self.problem, self.renderer
        kept = (p.theta.copy(), list(p.unknowns))
        if first is not None:
            candidates = [first]
        else:
            residual = Residual(r.views, images, self.stages[0] / 2, r.pick,
                                p.surface.size, fine=max(self.stages[0] / 6, 0.5))
            candidates = self._global_step(residual, kinds)
        if not candidates:
            raise ShadeEditError("the residual shows nowhere to begin an edit (is the shape"
                                 " seen fully in a view?)")
        best: dict[str, tuple] = {}  # per kind: the start that ends the first stage lowest
        for edit in candidates:
            p.theta, p.unknowns = kept[0].copy(), list(kept[1])
            p.add(edit)
            self._valid = (p.theta.copy(), list(p.unknowns))
            self.result.start.append(edit)
            self._stage(k, 0)
            loss = r.losses(r.render_all(p), self.stages[0])
            kind = p.unknowns[-1].kind
            if kind not in best or loss < best[kind][0]:
                best[kind] = (loss, p.theta.copy(), list(p.unknowns), edit)
            self.result.start.pop()
        ranked = sorted(best.values(), key=lambda b: b[0])
        finalists = ranked[:1] + [b for b in ranked[1:FINALISTS]
                                  if b[0] <= FINALIST_RATIO * ranked[0][0]]
        ends = []
        for _, theta, unknowns, edit in finalists:
            p.theta, p.unknowns = theta.copy(), list(unknowns)
            self._valid = (p.theta.copy(), list(p.unknowns))
            self.result.start.append(edit)
            for stage in range(1, len(self.stages)):
                self._stage(k, stage)
            # Kinds are told apart at the finest stage, by the score (a blurred loss after
            # the first stage took a scale for a turn: BENCHMARKS.md).
            score = r.score(p) if len(finalists) > 1 else None  # None: not needed
            ends.append((score, p.theta.copy(), list(p.unknowns), edit))
            self.result.start.pop()
        self.finalists = [{"kind": e[2][-1].kind, "score": e[0]} for e in ends]
        _, p.theta, p.unknowns, edit = min(
            ends, key=lambda e: e[0] if e[0] is not None and np.isfinite(e[0]) else math.inf)
        self.result.start.append(edit)
        return kept

    def _from_neutral(self, k: int, kept, images, loss):
        """The ``k``-th edit's descent ended worse than the edits below it without it: begin
        it again with no effect, where it ended, and descend through the finer stages from
        the edits below it. The best of where the first descent ended, where the second
        did, and the edit with no effect stays (so an added edit never makes the match
        worse); (images, loss) of it."""
        p, r = self.problem, self.renderer
        ended = (p.theta.copy(), list(p.unknowns))
        neutral = SOLVABLE[ended[1][-1].kind].neutral(p.edits()[-1])
        if neutral is None:
            return images, loss
        p.theta, p.unknowns = kept[0].copy(), list(kept[1])
        p.add(self.editable.snap(neutral))
        still = (p.theta.copy(), list(p.unknowns))
        self._valid = still
        for stage in range(1, len(self.stages)):
            self._stage(k, stage)
        options = [(loss, images, ended)]
        again = r.render_all(p)
        options.append((r.losses(again, 0.0), again, (p.theta.copy(), list(p.unknowns))))
        p.theta, p.unknowns = still[0].copy(), list(still[1])
        again = r.render_all(p)
        options.append((r.losses(again, 0.0), again, still))
        new, images, (p.theta, p.unknowns) = min(options, key=lambda o: o[0])
        return images, new

    def _global_step(self, residual: Residual, kinds) -> list[Edit]:
        """The ``starts`` best proposals by one render each at the coarsest blur; the best
        of each kind first."""
        p, r = self.problem, self.renderer
        scored = []
        for kind in kinds:
            for edit in SOLVABLE[kind].guesses(residual, self.kernel):
                try:
                    edit = self.editable.snap(edit)
                    p.add(edit)
                except ShadeEditError:
                    continue
                try:
                    scored.append((r.losses(r.render_all(p), self.stages[0]), kind, edit))
                finally:
                    p.pop()
        scored.sort(key=lambda s: s[0])
        firsts = []
        for kind in kinds:
            firsts += [s for s in scored if s[1] == kind][:1]
        firsts.sort(key=lambda s: s[0])
        rest = [s for s in scored if s not in firsts]
        return [s[2] for s in firsts + rest[:max(0, self.starts - len(firsts))]]

    def _polish(self) -> list[np.ndarray]:
        """Levenberg-Marquardt on the unblurred loss, from where the descent ended.

        Adam's steps are as long whatever the gradient, so near the answer it circles it; a
        Gauss-Newton step is sized by the curvature. The Jacobian is of the renders
        themselves (one render of the views per parameter, forward differences), all at
        one seed: correlated, so a difference is the edit's change, not noise.
        """
        p, r = self.problem, self.renderer
        p.recenter()
        seed = r.seed

        def residual(theta):
            p.theta = theta
            return np.concatenate([v.residual(img) for v, img in
                                   zip(r.views, r.render_all(p, seed), strict=True)])

        theta = p.theta.copy()
        f = residual(theta)
        cost = float(f @ f)
        h = POLISH_FD * p.steps()
        lam = 1e-3
        for _ in range(self.polish):
            jac = np.empty((len(f), len(theta)))
            for j in range(len(theta)):
                t = theta.copy()
                t[j] += h[j]
                try:
                    jac[:, j] = (residual(t) - f) / h[j]
                except ShadeEditError:
                    jac[:, j] = 0.0
            jtj, jtf = jac.T @ jac, jac.T @ f
            diag = np.maximum(np.diag(jtj), 1e-12 * max(np.diag(jtj).max(), 1e-30))
            for _ in range(4):
                try:
                    delta = np.linalg.solve(jtj + lam * np.diag(diag), -jtf)
                    p.theta = theta + delta
                    p.clamp()
                    trial = p.theta.copy()
                    g = residual(trial)
                except (ShadeEditError, np.linalg.LinAlgError):
                    lam *= 10
                    continue
                new = float(g @ g)
                if np.isfinite(new) and new < cost:
                    theta, f, cost = trial, g, new
                    lam = max(lam / 10, 1e-7)
                    break
                lam *= 10
            else:
                break
            self.result.history.append(cost)
            self.result.objective.append(cost)
            self.result.sigmas.append(0.0)
            self.bar.update(1)
            self.bar.set_postfix(loss=f"{cost:.3g}", sigma="LM")
        p.theta = theta
        return r.render_all(p)

    def _stage(self, k: int, stage: int) -> None:
        p, r = self.problem, self.renderer
        count = self.per_stage[stage]
        if count == 0:
            return
        sigma = self.stages[stage]
        p.recenter()
        # Finer stages take smaller steps: Adam's steps are as long whatever the gradient,
        # and near the answer a long one jumps past it.
        shrink = (sigma + 1) / (self.stages[0] + 1)
        rates = p.rates() * self.learning_rate * shrink
        adam = Adam(rates)
        # One seed per stage: a deterministic descent within it, and no overfitting to one
        # set of pixel samples over the whole solve.
        stage_seed = (r.seed + 7919 * (k * len(self.stages) + stage + 1)) % 2**32
        best = None
        for i in range(count):
            try:
                objective, fine, grad = r.gradient(p, sigma, stage_seed)
            except ShadeEditError:
                # The step took an edit where the surface does not reach (its points on two
                # parts of the mesh): back to the last place that worked, smaller steps.
                p.theta, p.unknowns = self._valid[0].copy(), list(self._valid[1])
                adam = Adam(rates * 0.5 ** (1 + i % 4))
                objective, fine, grad = r.gradient(p, sigma, stage_seed)
            self._valid = (p.theta.copy(), list(p.unknowns))
            if sigma == 0 and (best is None or fine < best[0]):
                best = (fine, p.theta.copy(), list(p.unknowns))
            if np.isfinite(grad).all():
                # Cosine decay within a stage: long steps first, then settle (to 5%).
                decay = 0.05 + 0.475 * (1 + math.cos(math.pi * i / max(count, 1)))
                p.theta = p.theta + adam.step(grad, decay)
                p.clamp()
            self.result.objective.append(objective)
            self.result.history.append(fine)
            self.result.sigmas.append(sigma)
            self.bar.update(1)
            self.bar.set_postfix(loss=f"{fine:.3g}", sigma=f"{sigma:.3g}")
        if best is not None:  # at full resolution: the best place it has been
            _, p.theta, p.unknowns = best
