"""Every argument of inverse.solve, Target and Strokes is checked: a table of bad inputs.

Each row must raise a ShadeEditError that names the argument, before any work that could
change the session: afterwards the session has no edit and renders bit for bit as before
(its scene parameters, light included, are its own again).
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import SPHERE_XML

import mi_shadeedit as se
from mi_shadeedit import inverse as inv
from mi_shadeedit.edits import Drag, Split
from mi_shadeedit.errors import ShadeEditError

R = 24


@pytest.fixture(scope="module")
def world():
    s = se.Session(SPHERE_XML, width=R, height=R)
    cam = s.camera((R, R))
    image = s.render(spp=2, sensor=cam)
    return s, cam, image, s.render(spp=2, sensor=cam)


def _drag(s):
    p = s.pick(R // 2, R // 2, sensor=s.camera((R, R))).point
    q = s.pick(R // 2 + 3, R // 2 + 2, sensor=s.camera((R, R))).point
    return Drag(p, q, radius=0.5)


def T(image=None, **kw):
    return lambda s, cam, img: [inv.Target(img if image is None else image, cam, **kw)]


def S(mask=None, **kw):
    def make(s, cam, img):
        m = np.zeros((R, R), bool)
        m[10:14, 10:14] = True
        return [inv.Strokes(m if mask is None else mask, sensor=cam, **kw)]
    return make


GOOD = T()
#: (name, what the message must say, targets maker, solve keyword arguments)
CASES = [
    # targets
    ("no targets", "at least one", lambda s, c, i: [], {}),
    ("a Target, not a list", "list of Target", lambda s, c, i: GOOD(s, c, i)[0], {}),
    ("targets None", "list of Target", lambda s, c, i: None, {}),
    ("targets a string", "list of Target", lambda s, c, i: "target.exr", {}),
    ("a bare array", "Target or Strokes", lambda s, c, i: [i], {}),
    # Target.image
    ("channels-first image", "channels-first", T(np.zeros((3, R, R))), {}),
    ("complex image", "real numbers", T(np.zeros((R, R, 3), complex)), {}),
    ("object image", "real numbers", T(np.zeros((R, R, 3), object)), {}),
    ("string image", "numbers", T("image.exr"), {}),
    ("ragged image", "image", T([[1, 2], [3]]), {}),
    ("1-D image", "(H, W, 3)", T(np.zeros(R)), {}),
    ("4-D image", "(H, W, 3)", T(np.zeros((1, R, R, 3))), {}),
    ("two channels", "(H, W, 3)", T(np.zeros((R, R, 2))), {}),
    ("NaN image", "finite", T(np.full((R, R, 3), np.nan)), {}),
    ("Inf image", "finite", T(np.full((R, R, 3), np.inf)), {}),
    ("negative image", ">= 0", T(np.full((R, R, 3), -1.0)), {}),
    ("wrong size for the sensor", "sensor renders", T(np.zeros((R + 8, R + 8, 3))), {}),
    # Refused before a copy of it is made (that one alone would be 224 GiB).
    ("an image too big to render", "100000x100000 pixels: at most 16384",
     T(np.broadcast_to(np.float32(0), (100_000, 100_000, 3))), {}),
    ("an image wider than a render", "20000x8 pixels: at most 16384",
     T(np.zeros((8, 20_000, 3), np.float32)), {}),
    ("a mask too big", "mask is 100000x100000",
     T(mask=np.broadcast_to(True, (100_000, 100_000))), {}),
    # Target.sensor, mask, weight, light
    ("sensor a string", "sensor must be a Mitsuba sensor",
     lambda s, c, i: [inv.Target(i, "camera")], {}),
    ("mask of the wrong shape", "mask must be", T(mask=np.ones((R, R + 1))), {}),
    ("empty mask", "covers no pixel", T(mask=np.zeros((R, R))), {}),
    ("mask of strings", "mask", T(mask=np.full((R, R), "x")), {}),
    ("NaN mask", "mask must be finite", T(mask=np.full((R, R), np.nan)), {}),
    ("negative mask", "mask must be >= 0", T(mask=-np.ones((R, R))), {}),
    ("weight 0", "weight", T(weight=0), {}),
    ("weight -1", "weight", T(weight=-1), {}),
    ("weight NaN", "weight", T(weight=math.nan), {}),
    ("weight a string", "weight", T(weight="1"), {}),
    ("weight True", "weight", T(weight=True), {}),
    ("light a string", "light", T(light="up"), {}),
    ("light of strings", "light", T(light=("1", "0", "0")), {}),
    ("light zero", "non-zero direction", T(light=(0, 0, 0)), {}),
    ("light of two numbers", "non-zero direction", T(light=(1, 0)), {}),
    ("light NaN", "light", T(light=(math.nan, 0, 1)), {}),
    # Strokes
    ("strokes without a mask", "needs a mask", lambda s, c, i: [inv.Strokes(None)], {}),
    ("strokes paint nothing", "paint no pixel", S(np.zeros((R, R), bool)), {}),
    ("stroke mask 3-D", "Strokes mask must be (H, W)", S(np.ones((R, R, 3))), {}),
    ("stroke mask of strings", "Strokes mask", S(np.full((R, R), "x")), {}),
    ("stroke value a string", "Strokes value", S(value="bright"), {}),
    ("stroke value NaN", "Strokes value must be finite", S(value=math.nan), {}),
    ("stroke value negative", "Strokes value must be >= 0", S(value=-0.5), {}),
    ("stroke value wrong shape", "Strokes value must be", S(value=np.ones((3, 5))), {}),
    ("stroke sign 2", "sign", S(sign=2), {}),
    ("stroke sign a string", "sign", S(sign="+"), {}),
    ("stroke sign True", "sign", S(sign=True), {}),
    ("stroke sign 0 without value", "need a value", S(sign=0), {}),
    ("stroke light a string", "light", S(light="left"), {}),
    # solve's own arguments
    ("edits NaN", "edits", GOOD, {"edits": math.nan}),
    ("edits 0", "edits", GOOD, {"edits": 0}),
    ("edits 17", "edits", GOOD, {"edits": 17}),
    ("edits a string", "edits", GOOD, {"edits": "2"}),
    ("edits 1.5", "edits", GOOD, {"edits": 1.5}),
    ("drags NaN", "edits", GOOD, {"drags": math.nan}),
    ("edits and drags", "not both", GOOD, {"edits": 1, "drags": 1}),
    ("kinds unknown", "not solvable", GOOD, {"kinds": ("bogus",)}),
    ("kinds empty", "at least one", GOOD, {"kinds": ()}),
    ("kinds a number", "kinds", GOOD, {"kinds": 3}),
    ("kinds not names", "not solvable", GOOD, {"kinds": ([1],)}),
    ("iterations None", "iterations", GOOD, {"iterations": None}),
    ("iterations 0", "iterations", GOOD, {"iterations": 0}),
    ("iterations a string", "iterations", GOOD, {"iterations": "10"}),
    ("iterations 1e9", "iterations", GOOD, {"iterations": 10**9}),
    ("spp None", "spp", GOOD, {"spp": None}),
    ("spp -1", "spp", GOOD, {"spp": -1}),
    ("spp 1e9", "spp", GOOD, {"spp": 10**9}),
    ("spp 2.5", "spp", GOOD, {"spp": 2.5}),
    ("seed -1", "seed", GOOD, {"seed": -1}),
    ("seed 2**32", "seed", GOOD, {"seed": 2**32}),
    ("seed None", "seed", GOOD, {"seed": None}),
    ("sigmas empty", "sigmas", GOOD, {"sigmas": ()}),
    ("sigmas (0,)", "coarsest", GOOD, {"sigmas": (0,)}),
    ("sigmas (-1,)", "sigmas", GOOD, {"sigmas": (-1,)}),
    ("sigmas (nan,)", "sigmas", GOOD, {"sigmas": (math.nan,)}),
    ("sigmas (1e6,)", "sigmas", GOOD, {"sigmas": (1e6,)}),
    ("sigmas a string", "sigmas", GOOD, {"sigmas": "6,3"}),
    ("sigmas of strings", "sigmas", GOOD, {"sigmas": ("6", "0")}),
    ("start of strings", "start[0]", GOOD, {"start": ["x"]}),
    ("start an edit, not a list", "list of edits", GOOD,
     {"start": Drag((0, -1, 0), (0.1, -1, 0), radius=0.5)}),
    ("start empty", "start", GOOD, {"start": []}),
    ("start a split", "not solvable", GOOD,
     {"start": [Split((0, -1, 0), (1, 0, 0), 0.3, 0.5)]}),
    ("starts 0", "starts", GOOD, {"starts": 0}),
    ("starts a string", "starts", GOOD, {"starts": "2"}),
    ("polish -1", "polish", GOOD, {"polish": -1}),
    ("polish None", "polish", GOOD, {"polish": None}),
    ("polish a fraction", "polish", GOOD, {"polish": 1.5}),
    ("learning_rate 0", "learning_rate", GOOD, {"learning_rate": 0}),
    ("learning_rate NaN", "learning_rate", GOOD, {"learning_rate": math.nan}),
    ("learning_rate a string", "learning_rate", GOOD, {"learning_rate": "fast"}),
    ("integrator a string", "integrator", GOOD, {"integrator": "direct"}),
    ("correlated a string", "correlated", GOOD, {"correlated": "yes"}),
    ("push a string", "push", GOOD, {"push": "no"}),
    ("progress 1", "progress", GOOD, {"progress": 1}),
    ("plot into a missing folder", "does not exist", GOOD,
     {"plot": "/nonexistent-folder/loss.png"}),
    ("plot a folder", "is a folder", GOOD, {"plot": "/tmp"}),
    ("plot a number", "plot path", GOOD, {"plot": 123}),
    ("plot not a PNG", "must end in .png", GOOD, {"plot": "/tmp/loss.xyz"}),
    ("an unknown argument", "unknown argument 'itres'", GOOD, {"itres": 3}),
    ("shape unknown", "nope", GOOD, {"shape": "nope"}),
]


#: Bad fields a Target or Strokes refuses when it is made, before any solve (the scene is
#: not needed to see them): (what, the message, the constructor call).
MADE = [
    ("two channels", "Target image must be (H, W, 3)",
     lambda: inv.Target(np.zeros((R, R, 2)))),
    ("NaN image", "Target image must be finite", lambda: inv.Target(np.full((R, R), np.nan))),
    ("mask of another size", f"Target mask must be (H, W) = ({R}, {R})",
     lambda: inv.Target(np.zeros((R, R, 3)), mask=np.ones((R, R + 1)))),
    ("outside unknown", "Target outside must be None or 'unchanged'",
     lambda: inv.Target(np.zeros((R, R, 3)), outside="rest")),
    ("weight 0", "Target weight must be finite and > 0",
     lambda: inv.Target(np.zeros((R, R, 3)), weight=0)),
    ("light zero", "Target light must be a non-zero direction",
     lambda: inv.Target(np.zeros((R, R, 3)), light=(0, 0, 0))),
    ("sensor a string", "Target sensor must be a Mitsuba sensor",
     lambda: inv.Target(np.zeros((R, R, 3)), "camera")),
    ("strokes without a mask", "Strokes needs a mask", lambda: inv.Strokes(None)),
    ("stroke sign 2", "Strokes sign must be -1, 0 or 1",
     lambda: inv.Strokes(np.ones((R, R)), sign=2)),
    ("stroke value of a wrong shape", "Strokes value must be",
     lambda: inv.Strokes(np.ones((R, R)), value=np.ones((3, 5)))),
]


@pytest.mark.parametrize("name, message, make", MADE, ids=[c[0] for c in MADE])
def test_a_target_refuses_a_bad_field_when_it_is_made(name, message, make):
    with pytest.raises(ShadeEditError, match=re.escape(message)):
        make()


def test_a_target_changed_after_it_was_made_is_checked_again(world):
    s, cam, image, _ = world
    target = inv.Target(image, cam)
    target.weight = -1
    with pytest.raises(ShadeEditError, match=re.escape("targets[0] weight must be finite")):
        inv.solve(s, [target], iterations=2, progress=False)
    assert s.edit_count == 0


@pytest.mark.parametrize("name, message, targets, kwargs", CASES, ids=[c[0] for c in CASES])
def test_a_bad_input_is_a_shade_edit_error_and_changes_nothing(world, name, message, targets,
                                                                 kwargs):
    s, cam, image, before = world
    with pytest.raises(ShadeEditError, match=re.escape(message)):
        inv.solve(s, targets(s, cam, image), **{"iterations": 2, "progress": False, **kwargs})
    assert s.edit_count == 0
    assert np.array_equal(s.render(spp=2, sensor=cam), before)


def test_a_start_with_another_count_is_refused(world):
    s, cam, image, _ = world
    with pytest.raises(ShadeEditError, match="start holds 1"):
        inv.solve(s, [inv.Target(image, cam)], edits=2, start=[_drag(s)], progress=False)
    assert s.edit_count == 0


def test_nothing_is_pushed_when_the_solve_is_interrupted(world, monkeypatch):
    """An error inside the descent (here: a render that fails) pushes nothing and gives the
    scene its own edit data and light back."""
    s, cam, image, before = world
    from mi_shadeedit.inverse import solver

    calls = {"n": 0}
    real = solver.Renderer.gradient

    def failing(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(solver.Renderer, "gradient", failing)
    with pytest.raises(KeyboardInterrupt):
        inv.solve(s, [inv.Target(image * 0.5, cam)], iterations=8, progress=False)
    assert s.edit_count == 0
    assert np.array_equal(s.render(spp=2, sensor=cam), before)


def test_a_missing_plotting_library_is_named_before_the_solve(world, monkeypatch, tmp_path):
    import builtins

    s, cam, image, _ = world
    real_import = builtins.__import__

    def no_matplotlib(name, *a, **k):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(name)
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    with pytest.raises(ShadeEditError, match=r"mi_shadeedit\[plot\]"):
        inv.solve(s, [inv.Target(image, cam)], plot=tmp_path / "loss.png", progress=False)
    assert s.edit_count == 0
    assert not Path(tmp_path / "loss.png").exists()


@pytest.mark.parametrize("session", [None, "sphere", 3])
def test_solve_needs_a_session(world, session):
    _, cam, image, _ = world
    with pytest.raises(ShadeEditError, match="needs a Session"):
        inv.solve(session, [inv.Target(image, cam)], progress=False)


def test_the_image_tools_check_their_inputs(world):
    s, cam, image, _ = world
    with pytest.raises(ShadeEditError, match="one shape"):
        inv.psnr(image, image[: R // 2])
    with pytest.raises(ShadeEditError, match="psnr mask must be"):
        inv.psnr(image, image, np.ones((3, 3), bool))
    with pytest.raises(ShadeEditError, match="selects no pixel"):
        inv.psnr(image, image, np.zeros((R, R), bool))
    with pytest.raises(ShadeEditError, match="one shape"):
        inv.highlight(image, image[:10])
    with pytest.raises(ShadeEditError, match="one shape"):
        inv.iou(np.ones((R, R), bool), np.ones((3, 3), bool))
    with pytest.raises(ShadeEditError, match="needs a Session"):
        inv.coverage(None)


def test_a_black_target_is_solved_not_a_crash(world):
    """An all-black target: psnr against it is -inf (not a math error), and a solve that
    chooses its own count runs: a drag can look every point up on the unlit side."""
    s, cam, image, _ = world
    black = np.zeros_like(image)
    assert inv.psnr(image, black) == -math.inf and inv.psnr(black, black) == math.inf
    before = len(s.edits)
    try:
        res = inv.solve(s, [inv.Target(black, cam)], iterations=4, progress=False)
        assert res.edits and len(s.edits) == before + len(res.edits)
        assert s.render(spp=2, sensor=cam).mean() < 0.1 * image.mean()
    finally:
        while len(s.edits) > before:
            s.undo()


@pytest.mark.parametrize("scale", [1.0, 255.0], ids=["the render itself", "255x too bright"])
def test_a_solve_that_keeps_no_edit_ends_with_none_pushed(world, scale):
    """``edits=None`` where no edit removes enough of the difference (the target is what the
    render shows, or far brighter than any edit can make it): the solve ends with no edit
    and says so, pushes nothing (its polish once raised a bare ValueError with no edit)."""
    s, cam, image, before = world
    res = inv.solve(s, [inv.Target(image * scale, cam)], iterations=2, progress=False)
    assert res.edits == [] and s.edit_count == 0
    assert not any(t["kept"] for t in res.tried)
    assert res.notes and np.isfinite(res.score)
    if scale == 1.0:  # nothing to do: said so
        assert not res.tried and "already matches" in res.notes[0]
    else:  # an edit tried and dropped: said why
        assert res.tried and "no edit was added" in res.notes[0], res.notes


def test_a_solve_that_drops_its_edit_says_why(world):
    """The target at another sample count than the solve's own (a user's 16 spp render):
    the solve's 2 spp render does not match it to 50 dB, so a drag is tried; it removes
    almost nothing and is dropped, and the notes say so first (they said "100% of the
    difference is left" alone)."""
    s, cam, _, before = world
    target = s.render(spp=16, sensor=cam)
    res = inv.solve(s, [inv.Target(target, cam)], iterations=2, progress=False)
    assert res.edits == [] and s.edit_count == 0 and res.tried
    assert res.notes[0].startswith("no edit was added: the best drag"), res.notes
    assert [f["score"] for f in res.tried[0]["finalists"]] == [None]
    assert np.array_equal(s.render(spp=2, sensor=cam), before)
    assert np.array_equal(s.render(spp=2, sensor=cam), before)


def test_a_kind_named_twice_is_solved_once():
    from mi_shadeedit.inverse.solver import _kinds

    assert _kinds(("drag", "scale", "drag")) == ("drag", "scale")
    assert _kinds("rotate") == ("rotate",)
