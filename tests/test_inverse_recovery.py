"""The inverse edit recovers what was made: hidden stacks of drags and operators on Mitsuba's
sphere and on coarse real-like meshes, and a highlight put where a moved light would put it.

Hidden stacks (made from pixels as a user makes them, with the editor's default radii: a
drag's 3 |A - B| along the surface, an operator's half the surface size) of 1, 2 and 3
edits, seen from as many cameras (and 4 on the sphere and the lumpy mesh, from 3); every
solve starts from the unedited object and is told the count (``edits=n``) and the kinds it
may use (drag, scale, rotate). PSNRs are on the pixels the object covers fully, result and
target rendered at the same 16 spp and seed. Held-out cameras are two the solve never saw.

Measured on this machine's 2 shared cores (AMD EPYC, 2026-12-18 night; pytest -s prints
them), against the issue's thresholds (>= 40 dB in view, >= 35 dB held out, each >= 10 dB
better than the unedited object), worst in view / worst held out: ball 1, 2, 3, 4 edits
61.6 / 64.0, 58.9 / 59.7, 50.1 / 46.9, 50.2 / 47.2 dB in 0.9, 5.2, 12, 21 s; lumpy 1-4
61.9 / 56.0, 61.7 / 62.3, 42.5 / 42.2, 43.0 / 42.1 dB in 8, 71, 122, 238 s; the figure 1-3
53.4 / 47.4, 53.7 / 44.1, 47.9 / 43.4 dB in 18, 128, 213 s. The whole file took 14.7
minutes. The figure's three-edit stack at render seeds 1 and 2 (not run here): 44.7 / 41.6
and 46.0 / 37.0 dB.
"""

import math
import time

import mitsuba as mi
import numpy as np
import pytest
from conftest import SPHERE_XML
from meshscene import write_scene
from scipy.ndimage import binary_dilation

import mi_shadeedit as se
from mi_shadeedit import inverse as inv
from mi_shadeedit.edits import Rotate, Scale
from mi_shadeedit.geometry import generate

R = 64
SPP = 16
VIEWS = ((0, 0), (-60, 15), (60, -10))
HELD = ((-35, 10), (30, 25))
KINDS = ("drag", "scale", "rotate")

BALL = """<scene version="3.0.0">
  <integrator type="direct"><integer name="emitter_samples" value="1"/>
    <integer name="bsdf_samples" value="0"/></integrator>
  <sensor type="perspective"><float name="fov" value="32"/>
    <transform name="to_world"><lookat origin="0, -4.5, 1.0" target="0, 0, 0" up="0, 0, 1"/>
    </transform>
    <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
    <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/>
      <string name="pixel_format" value="rgb"/><rfilter type="box"/></film></sensor>
  <shape type="sphere" id="ball"><bsdf type="shadeedit"><float name="kd" value="0.6"/>
    <float name="ks" value="0.4"/><float name="exponent" value="30"/></bsdf></shape>
  <emitter type="directional"><vector name="direction" value="1.0, 1.5, -1.0"/>
    <rgb name="irradiance" value="1"/></emitter>
</scene>"""

#: Per surface: the first drag's pixel offset from the highlight, then the second and third
#: drags' (A, B) pixels (on the object, seen from the first camera).
DRAGS = {
    "ball": ((12, 9), ((20, 44), (26, 48)), ((46, 20), (41, 24))),
    "lumpy": ((12, 9), ((20, 44), (26, 48)), ((46, 20), (41, 24))),
    "figure": ((3, 12), ((30, 40), (33, 46)), ((31, 30), (28, 34))),
}


def _scene(kind, folder):
    """Mitsuba's analytic sphere, a coarse lumpy mesh (642 vertices, bumps of 25%), or a
    figure with an arm that nearly touches its body (642 vertices)."""
    if kind == "ball":
        path = folder / "ball.xml"
        path.write_text(BALL)
        return path
    if kind == "lumpy":
        v, f, _ = generate.lumpy_sphere(3, amplitude=0.25, seed=3)
        generate.write_obj(folder / "lumpy.obj", v, f)
        return write_scene(folder, "lumpy.obj", name="lumpy", size=R)
    pos, f, _ = generate.waving_figure(1, 3)
    generate.write_obj(folder / "figure.obj", pos[0], f)
    return write_scene(folder, "figure.obj", name="figure", size=R, origin=(0.3, -3.2, 0.5),
                       target=(0.3, 0, 0))


def _highlight(image, mask):
    lum = np.where(mask, image.mean(axis=2), -np.inf)
    y, x = np.unravel_index(int(np.argmax(lum)), lum.shape)
    return int(x), int(y)


def _hide(s, cam, kind, count):
    """Push the hidden stack: a drag of the highlight, a scale, a rotate, another drag
    (count of them)."""
    x, y = _highlight(s.render(spp=SPP, sensor=cam), inv.coverage(s, cam) >= 1)
    first, second, third = DRAGS[kind]
    b = (x + first[0], y + first[1])

    def at(px):
        return s.pick(*px, sensor=cam, nearest=True).point

    size = s.editable().surface.size
    made = [s.drag(at((x, y)), at(b))]
    if count >= 2:
        made.append(s.edit(Scale(at(b), 1.6, 0.5 * size)))
    if count >= 3:
        made.append(s.edit(Rotate(at(b), 35.0, 0.5 * size)))
    if count >= 4:
        made.append(s.drag(at(second[0]), at(second[1])))
    del third
    return made


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("inverse-recovery")


CASES = [("ball", 1), ("ball", 2), ("ball", 3), ("ball", 4), ("lumpy", 1), ("lumpy", 2),
         ("lumpy", 3), ("lumpy", 4), ("figure", 1), ("figure", 2), ("figure", 3)]


@pytest.mark.parametrize("kind, count", CASES, ids=[f"{k}-{n}" for k, n in CASES])
def test_a_hidden_stack_is_recovered_in_view_and_from_cameras_not_used(kind, count, folder):
    s = se.Session(_scene(kind, folder), width=R, height=R)
    views = VIEWS[:count]  # three cameras for four edits
    cams = {v: s.camera((R, R), azimuth=v[0], elevation=v[1]) for v in views + HELD}
    masks = {v: inv.coverage(s, c) >= 1 for v, c in cams.items()}
    plain = {v: s.render(spp=SPP, sensor=c) for v, c in cams.items()}
    hidden = _hide(s, cams[views[0]], kind, count)
    want = {v: s.render(spp=SPP, sensor=c) for v, c in cams.items()}
    for _ in hidden:
        s.undo()
    t0 = time.perf_counter()
    res = inv.solve(s, [inv.Target(want[v], cams[v]) for v in views], edits=count,
                    kinds=KINDS, progress=False)
    seconds = time.perf_counter() - t0
    got = {v: s.render(spp=SPP, sensor=c) for v, c in cams.items()}
    before = {v: inv.psnr(plain[v], want[v], masks[v]) for v in cams}
    after = {v: inv.psnr(got[v], want[v], masks[v]) for v in cams}
    print(f"\n{kind}, {count} hidden ({[e.type for e in hidden]}) from {len(views)} view(s):"
          f" solved {[e.type for e in res.edits]} in {seconds:.1f} s;"
          + "".join(f" {v}{'*' if v in views else ''} {before[v]:.1f} -> {after[v]:.1f} dB;"
                    for v in cams))
    assert len(res.edits) == count and list(s.edits.drags) == res.edits
    for v in views:
        assert after[v] >= 40, (v, after, res.edits)
    for v in HELD:
        assert after[v] >= 35, (v, after, res.edits)
    for v in cams:
        assert after[v] >= before[v] + 10, (v, before, after)



def test_the_count_and_kinds_are_chosen_when_not_given(folder):
    """``edits=None``: a hidden drag and scale on the sphere, solved without the count."""
    s = se.Session(_scene("ball", folder), width=R, height=R)
    cams = {v: s.camera((R, R), azimuth=v[0], elevation=v[1]) for v in VIEWS[:2] + HELD}
    masks = {v: inv.coverage(s, c) >= 1 for v, c in cams.items()}
    hidden = _hide(s, cams[VIEWS[0]], "ball", 2)
    want = {v: s.render(spp=SPP, sensor=c) for v, c in cams.items()}
    for _ in hidden:
        s.undo()
    res = inv.solve(s, [inv.Target(want[v], cams[v]) for v in VIEWS[:2]], kinds=KINDS,
                    progress=False)
    after = {v: inv.psnr(s.render(spp=SPP, sensor=c), want[v], masks[v])
             for v, c in cams.items()}
    print(f"\nchosen: {[e.type for e in res.edits]}; tried"
          f" {[(t['kind'], t['kept']) for t in res.tried]};"
          + "".join(f" {v} {after[v]:.1f} dB;" for v in cams))
    assert 1 <= len(res.edits) <= inv.MAX_AUTO
    assert [t["kind"] for t in res.tried if t["kept"]] == [e.type for e in res.edits]
    assert min(after[v] for v in VIEWS[:2]) >= 40
    assert min(after[v] for v in HELD) >= 35


def _rotated(direction, degrees):
    """``direction`` turned by ``degrees`` about the vertical (z)."""
    a = math.radians(degrees)
    rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    return rot @ np.asarray(direction, np.float64)


def _mitsuba(light=(1.0, 1.5, -1.0), ks=0.4, n=30):
    """The paper's sphere scene rendered by Mitsuba itself (mi.load_file, mi.render)."""
    scene = mi.load_file(str(SPHERE_XML), light=", ".join(map(str, light)), width=R,
                         height=R, ks=ks, n=n)
    return np.array(mi.render(scene, spp=SPP), np.float64)[..., :3]


def test_a_highlight_goes_where_a_light_moved_by_20_degrees_puts_it():
    """The target: the scene rendered by Mitsuba with its light turned 20 degrees. Asked for
    inside the two highlights (the target's and the render's, at half maximum, dilated), the
    rest as it is (``outside="unchanged"``): the solved highlight overlaps the target's
    (IoU >= 0.7) and the rest of the object stays within 2% of the unedited render."""
    light = (1.0, 1.5, -1.0)
    moved = _rotated(light, 20)
    target, target_diffuse = _mitsuba(moved), _mitsuba(moved, ks=0.0)
    s = se.Session(SPHERE_XML, width=R, height=R)
    cam = s.camera((R, R))
    before = s.render(spp=SPP, sensor=cam)
    assert np.array_equal(before, _mitsuba(light))  # the same renderer, the light not moved
    on = inv.coverage(s, cam) >= 1
    wanted = inv.highlight(target, target_diffuse, on)
    shown = inv.highlight(before, _mitsuba(light, ks=0.0), on)
    assert inv.iou(wanted, shown) < 0.2  # the highlight must travel
    mask = binary_dilation(wanted | shown, iterations=3)
    res = inv.solve(s, [inv.Target(target, cam, mask=mask, outside="unchanged")],
                    progress=False)
    after = s.render(spp=SPP, sensor=cam)
    ks = next(k for k in s.params.keys() if k.endswith(".ks"))
    own = s.params[ks]
    s.params[ks] = 0.0
    s.params.update()
    after_diffuse = s.render(spp=SPP, sensor=cam)
    s.params[ks] = own
    s.params.update()
    solved = inv.highlight(after, after_diffuse, on)
    rest = on & ~binary_dilation(wanted | shown, iterations=RIM)
    change = np.abs(after - before).max(axis=2)[rest] / before.max()
    print(f"\nlight moved 20 degrees: IoU {inv.iou(wanted, shown):.2f} ->"
          f" {inv.iou(wanted, solved):.2f}; rest of the object (outside the highlights"
          f" and {RIM} px around them): max change {100 * change.max():.2f}%, 99th percentile"
          f" {100 * np.percentile(change, 99):.2f}% of the peak; edits"
          f" {[(e.type, round(e.radius, 3)) for e in res.edits]}; {res.notes}")
    assert inv.iou(wanted, solved) >= 0.7
    assert change.max() <= 0.02


#: Pixels around the two highlights that a drag moving one onto the other necessarily
#: reshades (its kernel's rim).
RIM = 6


def test_a_broader_highlight_of_another_material_is_matched_by_a_scale():
    """The target: the scene rendered by Mitsuba with another material, a Phong exponent of
    12 instead of 30 (a broader highlight). A shading edit cannot change the material, but a
    scale > 1 about the highlight spreads it: the solve, free to pick a drag or a scale,
    picks a scale, the highlight's IoU with the target's at half maximum goes from 0.45 to
    >= 0.8, and the notes say what is left (the diffuse falloff the scale also spreads)."""
    target, diffuse = _mitsuba(n=12), _mitsuba(ks=0.0)
    s = se.Session(SPHERE_XML, width=R, height=R)
    cam = s.camera((R, R))
    on = inv.coverage(s, cam) >= 1
    before = s.render(spp=SPP, sensor=cam)
    wanted = inv.highlight(target, diffuse, on)
    res = inv.solve(s, [inv.Target(target, cam)], edits=1, kinds=("drag", "scale"),
                    progress=False)
    after = s.render(spp=SPP, sensor=cam)
    iou = (inv.iou(inv.highlight(before, diffuse, on), wanted),
           inv.iou(inv.highlight(after, diffuse, on), wanted))
    print(f"\nexponent 30 -> 12: {res.edits}; IoU {iou[0]:.2f} -> {iou[1]:.2f}; PSNR"
          f" {inv.psnr(before, target, on):.1f} -> {inv.psnr(after, target, on):.1f} dB;"
          f" {res.notes}")
    assert [e.type for e in res.edits] == ["scale"] and res.edits[0].factor > 1.2
    assert iou[0] < 0.6 and iou[1] >= 0.8
    assert inv.psnr(after, target, on) >= inv.psnr(before, target, on) + 8
    assert res.notes and "left" in res.notes[0]
