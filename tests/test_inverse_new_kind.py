"""A new edit kind becomes solvable without touching the solver: a split, registered here.

The product's solvable kinds are drag, scale and rotate. This file adds ``split`` (Anjyo's
operator that parts the highlight into two copies) as a user would: a subclass of
:class:`~mi_shadeedit.inverse.unknowns.Unknown` with its parameters, the edit they make and
where a new one begins, registered with ``@solvable``. Then a hidden split on Mitsuba's
sphere is recovered from one view, as the built-in kinds are (test_inverse_recovery).
"""

import math

import numpy as np
import pytest
from test_inverse_recovery import BALL, HELD, SPP, VIEWS, R, _highlight

import mi_shadeedit as se
from mi_shadeedit import inverse as inv
from mi_shadeedit.edits import Split
from mi_shadeedit.inverse import unknowns


class SplitUnknown(unknowns.Unknown):
    """Split: C in a chart, the axis' angle in the tangent plane, log separation, log r."""

    kind = "split"
    names = ("u_C", "v_C", "angle", "log_sep", "log_r")

    def _charts(self, edit):
        return [unknowns.Chart(self.surface, edit.center)]

    def _theta(self, edit):
        chart, d = self.charts[0], np.asarray(edit.direction, np.float64)
        return np.array([0.0, 0.0, math.atan2(d @ chart.t2, d @ chart.t1),
                         math.log(edit.separation), math.log(edit.radius)])

    def make(self, theta):
        uc, vc, angle, log_sep, log_r = theta
        chart = self.charts[0]
        axis = math.cos(angle) * chart.t1 + math.sin(angle) * chart.t2
        return Split(chart.point(uc, vc), tuple(axis), float(math.exp(log_sep)),
                     float(math.exp(log_r)), self.kernel, self.distance)

    def reach(self, edit):
        return np.asarray(edit.center), float(edit.radius), float(edit.max_step())

    @classmethod
    def guesses(cls, residual, kernel):
        """C on the current highlight; two axes, two separations (one render each)."""
        vi = residual.ranked()[0]
        c = residual.pick(vi, residual.views[vi].highlight)
        if c is None:
            return []
        size = residual.surface_size
        return [Split(tuple(c), axis, f * size, 0.5 * size, kernel)
                for axis in ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)) for f in (0.15, 0.3)]


@pytest.fixture
def split_is_solvable():
    unknowns.solvable(SplitUnknown)
    yield
    unknowns.SOLVABLE.pop("split")


def test_a_kind_registered_outside_the_solver_is_solved(tmp_path, split_is_solvable):
    (tmp_path / "ball.xml").write_text(BALL)
    s = se.Session(tmp_path / "ball.xml", width=R, height=R)
    cams = {v: s.camera((R, R), azimuth=v[0], elevation=v[1]) for v in VIEWS[:1] + HELD}
    masks = {v: inv.coverage(s, c) >= 1 for v, c in cams.items()}
    plain = {v: s.render(spp=SPP, sensor=c) for v, c in cams.items()}
    x, y = _highlight(plain[VIEWS[0]], masks[VIEWS[0]])
    c = s.pick(x, y, sensor=cams[VIEWS[0]], nearest=True).point
    size = s.editable().surface.size
    s.edit(Split(c, (1.0, 0.0, 0.6), 0.25 * size, 0.5 * size))
    want = {v: s.render(spp=SPP, sensor=cam) for v, cam in cams.items()}
    s.undo()

    res = inv.solve(s, [inv.Target(want[VIEWS[0]], cams[VIEWS[0]])], edits=1, kinds=("split",),
                    progress=False)
    after = {v: inv.psnr(s.render(spp=SPP, sensor=cam), want[v], masks[v])
             for v, cam in cams.items()}
    before = {v: inv.psnr(plain[v], want[v], masks[v]) for v in cams}
    print(f"\nsplit solved as {res.edits}: " + "".join(
        f" {v} {before[v]:.1f} -> {after[v]:.1f} dB;" for v in cams))
    assert [e.type for e in res.edits] == ["split"]
    assert abs(res.edits[0].separation - 0.25 * size) < 0.05 * size  # the copies' distance
    assert after[VIEWS[0]] >= 40 and after[VIEWS[0]] >= before[VIEWS[0]] + 10
    # The held-out cameras see the split from the side (the unedited object scores 48-50 dB
    # there): the solve must not spoil them.
    assert all(after[v] >= max(35, before[v]) for v in HELD)


def test_an_unregistered_kind_is_refused_by_name(tmp_path):
    (tmp_path / "ball.xml").write_text(BALL)
    s = se.Session(tmp_path / "ball.xml", width=R, height=R)
    target = inv.Target(s.render(spp=1), s.camera((R, R)))
    with pytest.raises(se.ShadeEditError, match="'split' is not solvable"):
        inv.solve(s, [target], kinds=("split",), progress=False)
