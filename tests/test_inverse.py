"""Inverse edit: solve for drags from target images and painted strokes (mi_shadeedit.inverse).

The paper's sphere (the UV-sphere mesh of scenes/sphere.xml) at 64 x 64 on llvm_ad_rgb.
Targets are rendered with a hidden edit; every solve starts from the unedited sphere, whose
highlight lies far (20 to 30 pixels) from the target's. PSNRs are measured on the pixels the
object covers fully, with the result and the target rendered at the same 16 spp and seed, so
that they compare the edits and not the pixel samples. The chain rule is checked against
finite differences of the loss for a drag, a scale and a rotate on the UV sphere, on a coarse
mesh whose lattices are solved, and on Mitsuba's analytic sphere. Hidden stacks with
operators and real-like meshes: tests/test_inverse_recovery.py; bad inputs:
tests/test_inverse_inputs.py. pytest -s prints what each solve reached and took."""

import time

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from conftest import SPHERE_XML

import mi_shadeedit as se
from mi_shadeedit import inverse as inv
from mi_shadeedit.edits import Drag, Rotate, Scale
from mi_shadeedit.errors import ShadeEditError
from mi_shadeedit.inverse.problem import EVALUATED

R = 64
SPP = 16
#: Gradient steps per drag in the hidden-edit solves.
ITERATIONS = 24  # the default
#: A second light direction (travelling), for a target lit differently.
OTHER_LIGHT = (-1.0, 1.2, -0.6)


def _session(**params):
    return se.Session(SPHERE_XML, width=R, height=R, **params)


def _highlight(image, mask=None):
    lum = image.mean(axis=2)
    if mask is not None:
        lum = np.where(mask, lum, -np.inf)
    y, x = np.unravel_index(np.argmax(lum), lum.shape)
    return int(x), int(y)


def _hidden_drags(session, count):
    """1-3 drags made from pixels: the highlight dragged 28 pixels away, then smaller ones."""
    cam = session.camera((R, R))
    x, y = _highlight(session.render(spp=SPP, sensor=cam))
    pixels = [((x, y), (x + 22, y + 18), 1.0), ((20, 44), (28, 50), 0.5),
              ((46, 20), (40, 24), 0.4)][:count]

    def at(px):
        return session.pick(*px, sensor=cam).point

    return [(at(a), at(b), r) for a, b, r in pixels]


def _apply(session, drags):
    for a, b, r in drags:
        session.drag(a, b, radius=r)


@pytest.mark.parametrize("count", [1, 2, 3])
def test_hidden_edit_is_recovered(count, tmp_path):
    s = _session()
    cam = s.camera((R, R))
    mask = inv.coverage(s, cam) >= 1
    start_image = s.render(spp=SPP, sensor=cam)
    hidden = _hidden_drags(s, count)
    _apply(s, hidden)
    target = s.render(spp=SPP, sensor=cam)
    for _ in hidden:
        s.undo()
    # The start is far from the target: the highlight must travel ~28 pixels.
    assert np.hypot(*np.subtract(_highlight(start_image, mask), _highlight(target, mask))) > 20
    start_psnr = inv.psnr(start_image, target, mask)
    assert start_psnr < 20

    t0 = time.perf_counter()
    plot = tmp_path / "loss.png"
    res = inv.solve(s, [inv.Target(target, cam)], drags=count, iterations=ITERATIONS,
                    progress=False, plot=plot)
    seconds = time.perf_counter() - t0

    out = s.render(spp=SPP, sensor=cam)
    got = inv.psnr(out, target, mask)
    other_seed = inv.psnr(s.render(spp=SPP, seed=7, sensor=cam), target, mask)
    s_guess = _session()
    for g in res.start:
        s_guess.drag(g.source, g.target, radius=g.radius)
    guess = inv.psnr(s_guess.render(spp=SPP, sensor=cam), target, mask)
    print(f"\n{count} hidden drag(s): start {start_psnr:.1f} dB, residual guess {guess:.1f} dB,"
          f" solved {got:.1f} dB (result at another seed {other_seed:.1f} dB),"
          f" {seconds:.1f} s for {len(res.history)} iterations")
    assert got >= 35, (got, res.edits)
    assert got > guess + 5  # the descent, not the first guess, reaches the target

    # An ordinary edit stack: on the session, saved and loaded by a fresh session.
    assert len(res.edits) == count and list(s.edits.drags) == res.edits
    assert len(res.history) == len(res.objective) == len(res.sigmas) >= ITERATIONS * count
    s.save_edits(tmp_path / "solved.json")
    fresh = _session()
    fresh.load_edits(tmp_path / "solved.json")
    assert np.array_equal(fresh.render(spp=SPP, sensor=fresh.camera((R, R))), out)
    # The loss plot: a PNG of the history.
    bitmap = mi.Bitmap(str(plot))
    assert tuple(bitmap.size()) == (480, 240)
    pixels = np.array(bitmap)
    assert (pixels != 255).any(axis=2).sum() > 500  # axes and curves drawn


def test_highlight_stroke_moves_the_highlight_there():
    s = _session()
    cam = s.camera((R, R))
    before = s.render(spp=SPP, sensor=cam)
    mask = inv.coverage(s, cam) >= 1
    yy, xx = np.mgrid[0:R, 0:R]
    stroke = np.hypot(xx - 44, yy - 42) <= 3  # "highlight here", 27 pixels from the highlight
    assert not stroke[_highlight(before, mask)[::-1]]
    res = inv.solve(s, [inv.Strokes(stroke)], edits=1, progress=False)
    after = s.render(spp=SPP, sensor=cam)
    x, y = _highlight(after, mask)
    print(f"\nhighlight {_highlight(before, mask)} -> {(x, y)}; stroke mean"
          f" {before.mean(axis=2)[stroke].mean():.2f} -> {after.mean(axis=2)[stroke].mean():.2f}")
    assert stroke[y, x]
    assert after.mean(axis=2)[stroke].min() > 0.7  # bright over the whole stroke
    old = _highlight(before, mask)[::-1]
    assert after.mean(axis=2)[old] < 0.7  # moved, not copied: the old highlight is gone
    assert len(res.edits) == 1 and s.edits.drags == res.edits


def test_a_rough_hand_made_drag_is_refined():
    """``start``: refine a drag made by hand (source and target 4 pixels off, radius 40%)."""
    s = _session()
    cam = s.camera((R, R))
    mask = inv.coverage(s, cam) >= 1
    hidden = _hidden_drags(s, 1)
    _apply(s, hidden)
    target = s.render(spp=SPP, sensor=cam)
    s.undo()
    x, y = _highlight(s.render(spp=SPP, sensor=cam), mask)
    rough = s.drag_pixels((x + 4, y - 4), (x + 22 - 4, y + 18 + 4), sensor=cam, radius=1.4)
    before = inv.psnr(s.render(spp=SPP, sensor=cam), target, mask)
    s.undo()
    res = inv.solve(s, [inv.Target(target, cam)], start=[rough], iterations=40,
                    progress=False)
    after = inv.psnr(s.render(spp=SPP, sensor=cam), target, mask)
    print(f"\nrough drag {before:.1f} dB -> refined {after:.1f} dB")
    g = res.start[0]
    assert np.allclose([*g.source, *g.target, g.radius],
                       [*rough.source, *rough.target, rough.radius], atol=1e-9)
    assert len(s.edits) == 1
    assert after >= 35 > before


def test_darker_stroke_removes_the_highlight_from_it():
    s = _session()
    cam = s.camera((R, R))
    before = s.render(spp=SPP, sensor=cam)
    x, y = _highlight(before)
    yy, xx = np.mgrid[0:R, 0:R]
    stroke = np.hypot(xx - x, yy - y) <= 4  # "darker here", on the highlight
    inv.solve(s, [inv.Strokes(stroke, sign=-1)], edits=1, progress=False)
    after = s.render(spp=SPP, sensor=cam).mean(axis=2)
    # At most half as bright as before, on average over the stroke.
    assert after[stroke].mean() <= 0.55 * before.mean(axis=2)[stroke].mean()
    assert after.max() > 0.8  # the highlight moved, it did not go out


def test_multi_view_solve_holds_in_views_not_used():
    """Two views, one of them under another light; checked from three other views."""
    s, lit = _session(), _session(light=", ".join(map(str, OTHER_LIGHT)))
    hidden = _hidden_drags(s, 1)
    used = [(-30, 0), (30, 10)]
    held = [(0, 0), (0, 25), (35, -10)]
    cams = {v: s.camera((R, R), azimuth=v[0], elevation=v[1]) for v in used + held}
    _apply(s, hidden)
    _apply(lit, hidden)
    want = {v: s.render(spp=SPP, sensor=cams[v]) for v in held + used[:1]}
    want[used[1]] = lit.render(spp=SPP, sensor=lit.camera((R, R), azimuth=30, elevation=10))
    for _ in hidden:
        s.undo()
    masks = {v: inv.coverage(s, c) >= 1 for v, c in cams.items()}
    before = {v: inv.psnr(s.render(spp=SPP, sensor=cams[v]), want[v], masks[v]) for v in held}

    t0 = time.perf_counter()
    targets = [inv.Target(want[used[0]], cams[used[0]]),
               inv.Target(want[used[1]], cams[used[1]], light=OTHER_LIGHT)]
    res = inv.solve(s, targets, edits=1, iterations=120, progress=True)
    seconds = time.perf_counter() - t0
    after = {v: inv.psnr(s.render(spp=SPP, sensor=cams[v]), want[v], masks[v]) for v in held}
    errors = {v: float(np.abs(s.render(spp=SPP, sensor=cams[v]) - want[v])[masks[v]].max())
              for v in held}
    print(f"\nmulti-view ({seconds:.1f} s): held-out views (azimuth, elevation):"
          + "".join(f" {v}: {before[v]:.1f} -> {after[v]:.1f} dB (max error {errors[v]:.3f});"
                    for v in held))
    for v in held:
        assert after[v] >= 35, (v, after, res.edits)
    # The scene's light is back after the solve.
    plain = _session()
    for g in res.edits:
        plain.drag(g.source, g.target, radius=g.radius)
    assert np.array_equal(plain.render(spp=4, sensor=plain.camera((R, R))),
                          s.render(spp=4, sensor=s.camera((R, R))))


def _ball_scene(tmp_path):
    """scenes/sphere.xml with Mitsuba's analytic sphere instead of the mesh."""
    scene = tmp_path / "ball.xml"
    scene.write_text(SPHERE_XML.read_text().replace(
        '<shape type="ply" id="sphere">\n        <string name="filename"'
        ' value="meshes/uvsphere.ply"/>', '<shape type="sphere" id="ball">'))
    return scene


def _edit(kind, a, b, surface):
    size = surface.size
    if kind == "drag":  # a third of the way
        third = surface.project_np((0.7 * np.asarray(a) + 0.3 * np.asarray(b))[None])[0]
        return Drag(a, tuple(third), radius=0.8)
    if kind == "scale":
        return Scale(b, 1.4, 0.5 * size)
    return Rotate(b, 30.0, 0.5 * size)


def _lumpy_scene(tmp_path):
    """A coarse lumpy mesh (642 vertices): its lattices are solved (MeshProblem)."""
    from meshscene import write_scene

    from mi_shadeedit.geometry import generate

    v, f, _ = generate.lumpy_sphere(3, amplitude=0.25, seed=3)
    generate.write_obj(tmp_path / "lumpy.obj", v, f)
    return write_scene(tmp_path, "lumpy.obj", name="lumpy", size=R)


@pytest.mark.parametrize("edit", ["drag", "scale", "rotate"])
@pytest.mark.parametrize("kind", ["mesh", "lattices", "analytic"])
def test_chain_rule_gradient_matches_finite_differences(kind, edit, tmp_path):
    """dL/dtheta from Dr.Jit and the host's part of the chain = finite differences of L.

    Mesh: Dr.Jit's dL/d(attributes) times the host's d(attributes)/d(theta); on a coarse
    mesh ("lattices") also dL/d(lattice samples) from the material's table. Analytic
    sphere: Dr.Jit's dL/d(packed edit record) through the per-shading-point lookup, times
    the host's d(record)/d(theta). For a drag and both operators.
    """
    from mi_shadeedit.inverse import problem as pb
    from mi_shadeedit.inverse import solver as sv
    from mi_shadeedit.inverse import targets as tg

    scene = {"mesh": SPHERE_XML, "lattices": _lumpy_scene(tmp_path),
             "analytic": _ball_scene(tmp_path)}[kind]
    s = se.Session(scene, width=R, height=R)
    cam = s.camera((R, R))
    hidden = _hidden_drags(s, 1)
    _apply(s, hidden)
    target = s.render(spp=SPP, sensor=cam)
    s.undo()
    key = sv.light_key(s.params)
    views = tg.prepare_all(s, [inv.Target(target, cam)], s.editable(), key is not None)
    renderer = sv.Renderer(s, s.editable(), views, 2, 0, None, None, key)
    a, b, _ = hidden[0]
    start = s.editable().snap(_edit(edit, a, b, s.editable().surface))

    def problem(theta=None):
        p = pb.problem(s, s.editable(), pixels=R * R if kind == "lattices" else 0)
        p.add(start)
        p.recenter()  # on a mesh: the lattices of the start's stack, as a stage begins
        p.theta[:2] += [0.02, -0.01]  # off the chart's centre
        if theta is not None:
            p.theta = theta
        return p

    sigma, seed = 2.0, 3
    saved = [(f, dr.flag(f)) for f in pb.EVALUATED]
    try:
        if kind == "analytic":
            for f in pb.EVALUATED:
                dr.set_flag(f, False)
        p = problem()
        if kind == "lattices":
            assert p.lattices and p.lattice is not None and len(p.points) > p.n_vertices
        _, _, grad = renderer.gradient(p, sigma, seed)

        def loss(theta):
            image = renderer.render_all(problem(theta), seed)[0]
            return views[0].loss(image, sigma)[0]

        numeric = np.zeros_like(grad)
        for j in range(len(grad)):
            e = np.zeros_like(grad)
            e[j] = 2e-3
            numeric[j] = (loss(p.theta + e) - loss(p.theta - e)) / 4e-3
    finally:
        for f, value in saved:
            dr.set_flag(f, value)
        p.restore()
    cosine = grad @ numeric / (np.linalg.norm(grad) * np.linalg.norm(numeric))
    print(f"\n{kind} {edit}: chain rule {grad}\n      numeric    {numeric}\n"
          f"      cosine {cosine:.6f}")
    assert cosine > 0.999
    np.testing.assert_allclose(grad, numeric, rtol=0.02, atol=0.01 * np.abs(numeric).max())


def test_analytic_sphere_hidden_edit_is_recovered(tmp_path):
    """Mitsuba's analytic sphere: Dr.Jit differentiates the lookup itself."""
    s = se.Session(_ball_scene(tmp_path), width=R, height=R)
    cam = s.camera((R, R))
    mask = inv.coverage(s, cam) >= 1
    hidden = _hidden_drags(s, 1)
    _apply(s, hidden)
    target = s.render(spp=SPP, sensor=cam)
    s.undo()
    start = inv.psnr(s.render(spp=SPP, sensor=cam), target, mask)
    t0 = time.perf_counter()
    inv.solve(s, [inv.Target(target, cam)], edits=1, progress=False)
    seconds = time.perf_counter() - t0
    got = inv.psnr(s.render(spp=SPP, sensor=cam), target, mask)
    print(f"\nanalytic sphere: {start:.1f} -> {got:.1f} dB in {seconds:.1f} s")
    assert got >= 35
    assert all(dr.flag(f) for f in EVALUATED)  # Dr.Jit's modes are back


def test_solve_without_push_leaves_the_session_as_it_was():
    """Also the mi.render path: prb, whose adjoint pass uses a decorrelated seed."""
    s = _session()
    cam = s.camera((R, R))
    before = s.render(spp=4, sensor=cam)
    hidden = _hidden_drags(s, 1)
    _apply(s, hidden)
    target = s.render(spp=4, sensor=cam)
    s.undo()
    prb = se.load_dict({"type": "prb", "max_depth": 2})
    res = inv.solve(s, [inv.Target(target, cam)], edits=1, iterations=8, push=False,
                    progress=False, integrator=prb)
    assert len(res.edits) == 1 and len(s.edits) == 0
    assert np.array_equal(s.render(spp=4, sensor=cam), before)
    assert res.history[-1] < 0.7 * res.history[0]  # it descends
    with pytest.raises(ShadeEditError, match="correlated"):
        inv.solve(s, [inv.Target(target, cam)], integrator=prb, correlated=True)


def test_each_step_size_runs_the_whole_schedule_and_the_better_match_is_kept(monkeypatch):
    """The schedule runs once per step size (solver.STEP_SCALES) and the descent whose edits
    match best at the scoring spp is the one pushed: the same as each step size's own
    solve, the one of them that scores lower (by the margin)."""
    from mi_shadeedit.inverse import solver

    s = _session()
    cam = s.camera((R, R))
    _apply(s, _hidden_drags(s, 1))
    target = s.render(spp=SPP, sensor=cam)
    s.undo()

    def run(**kw):
        return inv.solve(s, [inv.Target(target, cam)], edits=1, iterations=8, progress=False,
                         **kw)

    alone = {}
    for scale in solver.STEP_SCALES:
        monkeypatch.setattr(solver, "STEP_SCALES", (scale,))
        alone[scale] = run(push=False)
    monkeypatch.undo()
    assert len(solver.STEP_SCALES) >= 2
    both = run()
    assert [d["step"] for d in both.descents] == list(solver.STEP_SCALES)
    # Dr.Jit's parallel sums make a solve reproducible to about 1e-5, not bit for bit.
    assert [d["score"] for d in both.descents] == pytest.approx(
        [alone[k].score for k in solver.STEP_SCALES], rel=1e-3)
    best = solver.STEP_SCALES[0]  # a later step size only where it is clearly better
    for k in solver.STEP_SCALES[1:]:
        if alone[k].score < (1 - solver.SCORE_MARGIN) * alone[best].score:
            best = k
    assert [d["kept"] for d in both.descents] == [k == best for k in solver.STEP_SCALES]
    assert both.edits == list(s.edits.drags) and len(both.edits) == len(alone[best].edits)
    for e, f in zip(both.edits, alone[best].edits, strict=True):
        assert type(e) is type(f)
        np.testing.assert_allclose(np.concatenate([e.source, e.target, [e.radius]]),
                                   np.concatenate([f.source, f.target, [f.radius]]), atol=1e-3)
    assert both.score == pytest.approx(alone[best].score, rel=1e-3) and np.isfinite(both.score)


def test_with_several_kinds_each_kind_descends_and_the_one_that_scores_best_is_kept():
    """An added edit's best start of each kind descends every stage, and the one that scores
    best stays (a blurred loss after the first stage tells a scale from a turn badly). With
    one start a kind, each kind's descent is that kind's own solve: per step size, the
    solve's score is the lowest of theirs, and its edit is that kind."""
    from mi_shadeedit.inverse import solver

    s = _session()
    cam = s.camera((R, R))
    x, y = _highlight(s.render(spp=SPP, sensor=cam))
    centre = s.pick(x + 6, y + 4, sensor=cam).point
    s.edit(Scale(centre, 1.5, 0.5 * s.editable().surface.size))
    target = s.render(spp=SPP, sensor=cam)
    s.undo()

    def run(kinds):
        return inv.solve(s, [inv.Target(target, cam)], edits=1, kinds=kinds, starts=1,
                         iterations=8, polish=0, push=False, progress=False)

    both = run(("drag", "scale"))
    alone = {k: run((k,)) for k in ("drag", "scale")}
    finalists = both.tried[0]["finalists"]
    print(f"\nfinalists {finalists}; alone"
          f" {[(k, [d['score'] for d in r.descents]) for k, r in alone.items()]}")
    assert sorted(f["kind"] for f in finalists) == ["drag", "scale"]
    for i, step in enumerate(solver.STEP_SCALES):
        scores = {k: r.descents[i]["score"] for k, r in alone.items()}
        assert both.descents[i]["step"] == step
        low, high = sorted(scores.values())
        assert low < 0.95 * high  # the kinds are told apart (else the case shows nothing)
        # (Dr.Jit's parallel sums make a solve reproducible to about 1e-5.)
        assert both.descents[i]["score"] == pytest.approx(low, rel=1e-3)
    kept = next(i for i, d in enumerate(both.descents) if d["kept"])
    winner = min(alone, key=lambda k: alone[k].descents[kept]["score"])
    assert [e.type for e in both.edits] == [winner]
    assert not s.edits.drags  # push=False


def test_an_ad_integrator_is_known_as_one_first_thing_in_a_process():
    """Mitsuba's Python integrators load from two module paths, each with its own
    ADIntegrator class: a prb loaded first thing in a process was taken for a non-AD
    integrator, rendered in its suspended-gradient render(), and the solve's first step
    raised a bare Dr.Jit RuntimeError (the suite hid it: another module loaded first).
    Also ``load_dict`` before any Session: it sets the default variant, as a Session does."""
    script = f"""
import numpy as np
import mi_shadeedit as se
from mi_shadeedit import inverse as inv
prb = se.load_dict({{"type": "prb", "max_depth": 2}})
s = se.Session({str(SPHERE_XML)!r}, width=24, height=24)
cam = s.camera((24, 24))
target = s.render(spp=4, sensor=cam)
try:
    inv.solve(s, [inv.Target(target, cam)], integrator=prb, correlated=True, progress=False)
except se.ShadeEditError as e:
    print("refused:", e)
res = inv.solve(s, [inv.Target(target, cam)], edits=1, iterations=2, polish=0, push=False,
                progress=False, integrator=prb)
print("solved", len(res.edits), bool(np.isfinite(res.score)))
"""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "refused: correlated gradients need a non-AD integrator" in r.stdout, r.stdout
    assert "solved 1 True" in r.stdout, r.stdout


def test_bad_inputs_are_one_line_errors(tmp_path):
    s = _session()
    cam = s.camera((R, R))
    with pytest.raises(ShadeEditError, match="at least one"):
        inv.solve(s, [])
    with pytest.raises(ShadeEditError, match="sensor renders"):
        inv.solve(s, [inv.Target(np.zeros((32, 32, 3)), cam)])
    with pytest.raises(ShadeEditError, match="paint no pixel"):
        inv.solve(s, [inv.Strokes(np.zeros((R, R), bool))])
    with pytest.raises(ShadeEditError, match="Target or Strokes"):
        inv.solve(s, [np.zeros((R, R, 3))])
    with pytest.raises(ShadeEditError, match="finite"):  # a NaN target would solve to NaN
        inv.solve(s, [inv.Target(np.full((R, R, 3), np.nan), cam)])
    with pytest.raises(ShadeEditError, match="Target weight"):  # refused when made
        inv.solve(s, [inv.Target(np.zeros((R, R, 3)), cam, weight=-1)])
    assert s.edit_count == 0
    ball = se.Session(_ball_scene(tmp_path), width=R, height=R)
    with pytest.raises(ShadeEditError, match="analytic shape needs a non-AD"):
        inv.solve(ball, [inv.Target(np.zeros((R, R, 3)), ball.camera((R, R)))],
                  integrator=se.load_dict({"type": "prb"}))


def test_what_cannot_be_matched_is_said_and_drawn(tmp_path):
    """A target with light the object does not have (a patch twice as bright as its
    highlight): the notes say a shading edit cannot add it, and the residual picture shows it
    red, where it is."""
    s = _session()
    cam = s.camera((R, R))
    image = s.render(spp=SPP, sensor=cam)
    target = image.copy()
    target[40:46, 20:26] = 2 * image.max()  # brighter than anything the sphere shows
    res = inv.solve(s, [inv.Target(target, cam)], edits=1, iterations=8, push=False,
                    progress=False)
    assert any("cannot add light" in n for n in res.notes), res.notes
    assert len(res.views) == 1 and res.views[0].matched < 1
    path = res.write_residual(tmp_path / "residual.png")
    pixels = np.array(mi.Bitmap(str(path)))
    assert pixels.shape == (R, 3 * R + 2, 3)
    panel = pixels[:, 2 * R + 2:].astype(int)
    red = (panel[..., 0] > 200) & (panel[..., 1] < 120)
    ys, xs = np.nonzero(red)
    assert len(ys) and 38 <= ys.mean() <= 48 and 18 <= xs.mean() <= 28  # the patch, in red
    with pytest.raises(ShadeEditError, match="view must be 0 to 0"):
        res.write_residual(tmp_path / "r.png", view=3)
    assert s.edit_count == 0


@pytest.mark.parametrize("shape", [(64, 64, 3), (40, 56), (128, 96, 3)])
@pytest.mark.parametrize("sigma", [0.7, 1.5, 6.0])
def test_the_blur_is_scipys_gaussian_with_zero_padding_and_self_adjoint(shape, sigma):
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(1)
    a, b = rng.random(shape), rng.random(shape)
    want = gaussian_filter(a, (sigma, sigma) + (0,) * (a.ndim - 2), mode="constant",
                           truncate=3.0)
    np.testing.assert_allclose(inv.blur(a, sigma), want, rtol=0, atol=1e-12)
    assert abs(np.sum(inv.blur(a, sigma) * b) - np.sum(a * inv.blur(b, sigma))) < 1e-9
    assert inv.blur(a, 0) is a


@pytest.mark.parametrize("edit", ["drag", "scale", "rotate"])
@pytest.mark.parametrize("kind", ["mesh", "lattices", "analytic"])
def test_a_kinds_neutral_edit_leaves_the_render_as_it_was(kind, edit, tmp_path):
    """Where an added edit's descent ended worse than the edits below it, the solver begins
    it again from the kind's neutral edit (``Unknown.neutral``): it must change nothing."""
    from mi_shadeedit.inverse.unknowns import SOLVABLE

    scene = {"mesh": SPHERE_XML, "lattices": _lumpy_scene(tmp_path),
             "analytic": _ball_scene(tmp_path)}[kind]
    s = se.Session(scene, width=R, height=R)
    a, b, _ = _hidden_drags(s, 1)[0]
    s.drag(a, b)  # an edit below it, so that the neutral one acts on a looked-up place
    before = s.render(spp=4)
    start = s.editable().snap(_edit(edit, a, b, s.editable().surface))
    neutral = SOLVABLE[edit].neutral(start)
    assert neutral.type == edit
    s.edit(neutral)
    # On a coarse mesh an edit's reach gets finer lattices, whose samples shade to within
    # 1e-3 of the vertices' interpolation; elsewhere the render is the same, bit for bit.
    np.testing.assert_allclose(s.render(spp=4), before, rtol=0,
                               atol=1e-3 if kind == "lattices" else 0)
    # ... and the edit it was made from does change it (the comparison can fail).
    s.undo()
    s.edit(start)
    assert np.abs(s.render(spp=4) - before).max() > 0.01
