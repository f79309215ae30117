"""The inverse edit: a solve's wall time, and what each choice of the schedule buys.

- *solve*: seconds of :func:`mi_shadeedit.inverse.solve` recovering hidden drags on the
  paper's sphere (``scenes/sphere.xml``, 18,721 vertices) from a start whose highlight is
  15 pixels away: one drag from one view at 64 x 64 (target <= 5 s), two drags from two
  views at 64 x 64 (<= 15 s) and at 128 x 128 (<= 60 s). Baseline, same run: the solve's
  own renders alone (the same views, spp and count of differentiable renders with their
  backward pass, on the unedited scene): what any gradient-based solve through Mitsuba
  pays. The PSNR reached (in view and from two cameras not used) is in ``info``.
- *choices*: the two-drag solve with each part of the schedule taken away (no
  Levenberg-Marquardt polish; one start; no coarse-to-fine blur; half and twice the
  iterations): PSNR in view and held out, seconds.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_shadeedit import Session, register
from mi_shadeedit import inverse as inv

from .core import Config, Row, benchmark
from .scenes import SPHERE_XML
from .timing import median

TARGETS = {(1, 1, 64): 5.0, (2, 2, 64): 15.0, (2, 2, 128): 60.0}
HELD = ((-35, 10), (30, 25))
VIEWS = ((0, 0), (-60, 15))


def _case(res: int, drags: int, views: int):
    """A session at ``res``, its targets (hidden drags rendered from ``views`` cameras), the
    held-out cameras' wanted images and masks."""
    s = Session(SPHERE_XML, width=res, height=res)
    cams = {v: s.camera((res, res), azimuth=v[0], elevation=v[1]) for v in VIEWS[:views] + HELD}
    image = s.render(spp=16, sensor=cams[VIEWS[0]])
    on = inv.coverage(s, cams[VIEWS[0]]) >= 1
    lum = np.where(on, image.mean(axis=2), -np.inf)
    y, x = np.unravel_index(int(np.argmax(lum)), lum.shape)
    k = res / 64
    pixels = [((x, y), (x + 12 * k, y + 9 * k)), ((20 * k, 44 * k), (26 * k, 48 * k))][:drags]
    cam = cams[VIEWS[0]]
    for a, b in pixels:
        s.drag(s.pick(*a, sensor=cam).point, s.pick(*b, sensor=cam).point)
    want = {v: s.render(spp=16, sensor=c) for v, c in cams.items()}
    for _ in pixels:
        s.undo()
    masks = {v: inv.coverage(s, c) >= 1 for v, c in cams.items()}
    targets = [inv.Target(want[v], cams[v]) for v in VIEWS[:views]]
    return s, cams, want, masks, targets


def _scores(s, cams, want, masks, views: int) -> dict:
    got = {v: inv.psnr(s.render(spp=16, sensor=c), want[v], masks[v]) for v, c in cams.items()}
    return {"psnr_in_view": round(min(got[v] for v in VIEWS[:views]), 1),
            "psnr_held_out": round(min(got[v] for v in HELD), 1)}


def _renders_alone(s, targets, count: int, spp: int = 2) -> float:
    """Seconds of ``count`` differentiable renders of the targets' views with a backward
    pass each, on the unedited scene (the normal attribute differentiated)."""
    editable = s.editable()
    key = editable.key_normal
    integrator = s.integrator
    start = time.perf_counter()
    for i in range(count):
        n = mi.Float(s.params[key])
        dr.enable_grad(n)
        s.params[key] = n
        s.params.update()
        for t in targets:
            image = integrator.render(s.scene, t.sensor, seed=i, spp=spp, develop=True,
                                      evaluate=False)
            dr.backward(dr.sum(image, axis=None))
        np.array(dr.grad(n))
    s.params[key] = mi.Float(dr.detach(s.params[key]))
    s.params.update()
    return time.perf_counter() - start


@benchmark("inverse solve", order=70)
def run_solve(cfg: Config) -> Iterator[Row]:
    """Seconds of a solve: 1 drag 1 view 64², 2 drags 2 views at 64² and 128²."""
    register()
    cases = cfg.pick([(1, 1, 64), (2, 2, 64), (2, 2, 128)], [(1, 1, 24)])
    iterations = cfg.pick(24, 4)
    for drags, views, res in cases:
        runs, base, scores = [], [], {}
        for _ in range(max(cfg.repeats // 3, 1)):
            s, cams, want, masks, targets = _case(res, drags, views)
            t0 = time.perf_counter()
            result = inv.solve(s, targets, edits=drags, iterations=iterations, progress=False)
            runs.append(time.perf_counter() - t0)
            scores = _scores(s, cams, want, masks, views)
            for _ in result.edits:
                s.undo()
            base.append(_renders_alone(s, targets, len(result.history)))
        target = TARGETS.get((drags, views, res))
        t = median(runs)
        yield Row("inverse solve", f"{drags} drag(s), {views} view(s), {res}x{res}", "s", t,
                  runs, baseline="the solve's renders alone", baseline_value=median(base),
                  baseline_runs=base, ratio=t / median(base),
                  ratio_label="x the cost of its renders",
                  target=f"<= {target:g} s" if target else "",
                  met=(t <= target) if target else None,
                  info={**scores, "iterations": len(result.history)})


@benchmark("inverse choices", order=71)
def run_choices(cfg: Config) -> Iterator[Row]:
    """PSNR and seconds of the two-drag solve with parts of its schedule taken away."""
    register()
    res = cfg.pick(64, 24)
    iterations = cfg.pick(24, 4)
    variants = {
        "default (2 starts, blur 6-3-1.5-0, 24 iterations, 4 LM steps)": {},
        "no Levenberg-Marquardt polish": {"polish": 0},
        "one start": {"starts": 1},
        "no coarse-to-fine (blur 1.5-0)": {"sigmas": (1.5, 0.0)},
        "half the iterations": {"iterations": max(iterations // 2, 2)},
        "twice the iterations": {"iterations": 2 * iterations},
    }
    if cfg.smoke:  # proves the variants run: two of them
        variants = dict(list(variants.items())[:2])
    for name, extra in variants.items():
        s, cams, want, masks, targets = _case(res, 2, 2)
        kwargs = {"edits": 2, "iterations": iterations, "progress": False, **extra}
        t0 = time.perf_counter()
        inv.solve(s, targets, **kwargs)
        seconds = time.perf_counter() - t0
        scores = _scores(s, cams, want, masks, 2)
        yield Row("inverse choices", name, "dB", scores["psnr_held_out"],
                  [scores["psnr_held_out"]], info={**scores, "seconds": round(seconds, 1)})
