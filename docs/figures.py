"""Regenerate the README's pictures: ``python docs/figures.py`` (about a minute on 2 cores).

- ``docs/demo.png``: ``shadeedit demo`` (the paper's Fig. 4).
- ``docs/spot.png``: Spot unedited and with ``scenes/spot_edits.json``, and the edit from
  another view.
- ``docs/pair.png``: the knot and the torus under path tracing, unedited and with
  ``scenes/knot_torus_edits.json`` (each object's own edits, one shared material).
- ``docs/operators.png``: the highlight operators on the sphere's circular highlight (top:
  unedited, scaled, split, squared; bottom: a drag's ellipse, rotated by 45, 90 and -45
  degrees).
- ``docs/inverse.png``: the inverse edit's residual picture (``Result.write_residual``): a
  target rendered by Mitsuba with another material (Phong exponent 12 instead of 30), the
  solved scale, and what is left (red: the target is brighter, blue: darker).
- ``docs/figure.png``, ``docs/figure.gif``: the waving figure's shot (``scenes/figure.xml``
  with ``scenes/figure_edits.json``, a 60-degree turntable): frames 0, 6, 12 and 18 unedited
  and edited, and the edited shot as a GIF (through ``shadeedit render-sequence``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import mi_shadeedit as se
from mi_shadeedit.cli import main as shadeedit
from mi_shadeedit.cli import write_image
from mi_shadeedit.labels import label

DOCS = Path(__file__).resolve().parent
SCENES = DOCS.parent / "scenes"


def row(images, letters="abcd"):
    scale = max(1, images[0].shape[0] // 128)
    gap = np.ones((images[0].shape[0], 4, 3), np.float32)
    out = []
    for im, c in zip(images, letters, strict=False):
        out += [label(im, f"({c})", scale), gap]
    return np.concatenate(out[:-1], axis=1)


def spot() -> None:
    s = se.Session(SCENES / "spot.xml", width=320, height=320)
    back = 0.03
    before = s.render(spp=64, background=back)
    s.load_edits(SCENES / "spot_edits.json")
    after = s.render(spp=64, background=back)
    side = s.render(spp=64, background=back, sensor=s.camera(azimuth=35, elevation=10,
                                                             alpha=True))
    write_image(DOCS / "spot.png", row([before, after, side]))


def pair() -> None:
    s = se.Session(SCENES / "knot_torus.xml", width=480, height=320)
    before = s.render(spp=256)
    s.load_edits(SCENES / "knot_torus_edits.json")
    after = s.render(spp=256)
    write_image(DOCS / "pair.png", row([before, after]))


def operators() -> None:
    """The highlight operators, Fig.-1 style, on ``scenes/sphere.xml`` (ks dominant).

    Top row: (a) unedited, (b) ``scale`` by 1.6, (c) ``split`` 0.4 apart along the camera's
    right, (d) ``square`` with axes along it; all about the highlight's centre C. Bottom row:
    (a) one drag makes the highlight an ellipse (as in ``demo``), (b)-(d) ``rotate`` about the
    ellipse's centre by 45, 90 and -45 degrees (counter-clockwise about the normal).
    """
    from mi_shadeedit.edits import Rotate, Scale, Split, Square

    size, back = 256, 0.03
    s = se.Session(SCENES / "sphere.xml", width=size, height=size, kd=0.15, ks=0.85)
    probe = se.Session(SCENES / "sphere.xml", width=size, height=size, kd=0.0, ks=1.0)

    def bright():  # centroid and radius (pixels) of the probe's thresholded highlight
        ys, xs = np.nonzero(probe.render(spp=16)[..., 0] > 0.5)
        return np.array([xs.mean(), ys.mean()]), np.sqrt(len(xs) / np.pi)

    def render():
        return s.render(spp=64, background=back)

    centroid, r_px = bright()
    c = s.pick(*centroid).point
    top = [render()]
    for op in (Scale(c, 1.6, 2.0), Split(c, (1, 0, 0), 0.4, 1.5), Square(c, (1, 0, 0), 1.0)):
        s.edit(op)
        top.append(render())
        s.undo()
    diagonal = np.array([1.0, 1.0]) / np.sqrt(2)
    a, b = tuple(centroid + r_px * diagonal), tuple(centroid + 3 * r_px * diagonal)
    s.drag_pixels(a, b)
    probe.drag_pixels(a, b)
    bottom = [render()]
    ellipse_center = s.pick(*bright()[0]).point
    for angle in (45, 90, -45):
        s.edit(Rotate(ellipse_center, angle, 1.5))
        bottom.append(render())
        s.undo()
    upper, lower = row(top), row(bottom)
    gap = np.ones((4, upper.shape[1], 3), np.float32)
    write_image(DOCS / "operators.png", np.concatenate([upper, gap, lower], axis=0))


def inverse() -> None:
    import mitsuba as mi

    from mi_shadeedit import inverse as inv

    size, xml = 128, str(SCENES / "sphere.xml")
    s = se.Session(xml, width=size, height=size)  # sets the variant Mitsuba renders in
    target = np.array(mi.render(mi.load_file(xml, width=size, height=size, n=12), spp=64))
    res = inv.solve(s, [inv.Target(target[..., :3], s.camera((size, size)))], edits=1,
                    kinds=("drag", "scale"), progress=False)
    res.write_residual(DOCS / "inverse.png")
    print(res.edits, res.notes)


def figure() -> None:
    import tempfile

    from mi_shadeedit.animation import CameraPath, MeshSequence, Shot

    frames = MeshSequence.from_pattern(SCENES / "meshes" / "figure" / "body_####.ply")
    rows = []
    for edits in (None, SCENES / "figure_edits.json"):
        s = se.Session(SCENES / "figure.xml", width=192, height=192)
        if edits is not None:
            s.load_edits(edits)
        shot = Shot(s, frames, camera=CameraPath.turntable(60))
        rows.append(row([shot.render(f, spp=128) for f in (0, 6, 12, 18)]))
    gap = np.ones((4, rows[0].shape[1], 3), np.float32)
    write_image(DOCS / "figure.png", np.concatenate([rows[0], gap, rows[1]], axis=0))
    with tempfile.TemporaryDirectory() as tmp:
        shadeedit(["render-sequence", "figure", "--meshes", "meshes/figure/body_####.ply",
                   "--edits", "figure_edits.json", "--orbit", "60", "--frames", "0:23:2",
                   "--resolution", "160x160", "--spp", "64", "-o", f"{tmp}/f_####.png",
                   "--preview", str(DOCS / "figure.gif"), "--fps", "6"])


if __name__ == "__main__":
    names = sys.argv[1:] or ["demo", "spot", "pair", "operators", "inverse", "figure"]
    if "demo" in names:
        shadeedit(["demo", "-o", str(DOCS / "demo.png")])
    if "spot" in names:
        spot()
    if "pair" in names:
        pair()
    if "operators" in names:
        operators()
    if "inverse" in names:
        inverse()
    if "figure" in names:
        figure()
