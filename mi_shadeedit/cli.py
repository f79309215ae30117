"""The ``shadeedit`` command: ``render``, ``demo`` and ``doctor``.

Every user error is one line on stderr and exit status 2; no output file is written unless the
whole render succeeded (it is written to a temporary file and renamed).
"""

from __future__ import annotations

import argparse
import os
import sys
from importlib import resources
from pathlib import Path

from .errors import ShadeEditError
from .fileio import atomic_output

IMAGE_EXTENSIONS = (".png", ".exr", ".jpg", ".jpeg")


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH, e.g. 512x512, got {text!r}") from None
    if w < 1 or h < 1 or w * h > 64_000_000:
        raise argparse.ArgumentTypeError(f"resolution out of range: {text}")
    return w, h


def _define(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    return key, value


def _background(text: str):
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected GREY or R,G,B, got {text!r}") from None
    if len(values) not in (1, 3) or not all(0 <= v < float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"expected GREY or R,G,B (finite, >= 0), got {text!r}")
    return values[0] if len(values) == 1 else values


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return n


def _check_output(path: str) -> Path:
    out = Path(path)
    if out.suffix.lower() not in IMAGE_EXTENSIONS:
        raise ShadeEditError(f"output must end in {', '.join(IMAGE_EXTENSIONS)}: {path}")
    if not out.parent.resolve().is_dir():
        raise ShadeEditError(f"output folder does not exist: {out.parent}")
    return out


def write_image(path: Path, image) -> None:
    """Write an (H, W, 3) float image (EXR linear; PNG/JPEG sRGB 8-bit) atomically."""
    import mitsuba as mi

    with atomic_output(path) as tmp:
        mi.util.write_bitmap(tmp, image, write_async=False)


def cmd_render(args) -> None:
    from .session import Session

    out = _check_output(args.output)
    params = dict(args.define or [])
    session = Session(args.scene, variant=args.variant, shape=args.shape, **params)
    if args.edits:
        session.load_edits(args.edits)
    image = session.render(spp=args.spp, resolution=args.resolution, seed=args.seed,
                           progress=True, background=args.background)
    write_image(out, image)
    print(f"wrote {out} ({image.shape[1]}x{image.shape[0]}, {len(session.edits)} edits)")


def demo_scene() -> Path:
    """Path of the paper's sphere scene: the installed copy, or the source tree's scenes/."""
    try:
        path = Path(str(resources.files("mi_shadeedit.scenes") / "sphere.xml"))
    except ModuleNotFoundError:  # running from a source checkout that is not installed
        path = Path(__file__).resolve().parents[1] / "scenes" / "sphere.xml"
    if not path.is_file():
        raise ShadeEditError(f"the demo scene is missing: {path}; reinstall mi_shadeedit")
    return path


#: Linear grey behind the demo's sphere, so that its unlit side shows against it.
DEMO_BACKGROUND = 0.03


def demo_images(spp: int = 16, size: int = 256, variant: str | None = None):
    """The paper's Fig. 4: (a) unedited, (b) edited, (c) and (d) the edit from other views."""
    from .session import Session

    scene = demo_scene()
    session = Session(scene, variant=variant)
    res, back = (size, size), DEMO_BACKGROUND
    images = [session.render(spp=spp, resolution=res, background=back)]
    # Grab the lower-right edge of the highlight and pull it outward: the round highlight
    # stretches into an ellipse and the diffuse falloff around it shifts.
    session.load_edits(scene.parent / "fig1_edits.json")
    images.append(session.render(spp=spp, resolution=res, background=back))
    for azimuth, elevation in ((20, 20), (45, -10)):
        cam = session.camera(res, azimuth=azimuth, elevation=elevation, alpha=True)
        images.append(session.render(spp=spp, sensor=cam, background=back))
    return images


def cmd_demo(args) -> None:
    import numpy as np

    out = _check_output(args.output)
    from .labels import label

    images = demo_images(spp=args.spp, size=args.size, variant=args.variant)
    scale = max(1, args.size // 128)
    images = [label(im, f"({c})", scale) for im, c in zip(images, "abcd", strict=True)]
    gap = np.ones((args.size, 4, 3), np.float32)
    row = [images[0]]
    for im in images[1:]:
        row += [gap, im]
    write_image(out, np.concatenate(row, axis=1))
    print(f"wrote {out}: (a) unedited, (b) edited, (c), (d) edited from two other views")


def cmd_doctor(args) -> None:
    import drjit as dr
    import mitsuba as mi

    from .variant import check_llvm, set_variant

    variant = set_variant(args.variant)
    print(f"mitsuba        {mi.__version__}")
    print(f"drjit          {dr.__version__}")
    print(f"variant        {variant}")
    if variant.startswith("llvm_"):
        version = ".".join(map(str, check_llvm()))
        path = os.environ.get("DRJIT_LIBLLVM_PATH", "(found by drjit's own search)")
        print(f"llvm           {version} at {path}")
    print(f"threads        {dr.thread_count()}")
    cache = os.environ.get("DRJIT_CACHE_DIR") or (
        os.path.join(os.environ["HOME"], ".drjit") if os.environ.get("HOME") else None
    )
    print(f"kernel cache   {cache or 'none (HOME and DRJIT_CACHE_DIR unset)'}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="shadeedit", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a scene, optionally with an edit file")
    r.add_argument("scene", help="Mitsuba XML scene with a shadeedit material")
    r.add_argument("--edits", help="edit file (JSON, version 1)")
    r.add_argument("--shape", help="id of the shape the edits apply to (default: the first"
                                   " editable one)")
    r.add_argument("-o", "--output", default="render.png", help="PNG, JPEG or EXR path")
    r.add_argument("--spp", type=_positive, help="samples per pixel (default: the scene's)")
    r.add_argument("--resolution", type=_resolution, help="WxH (default: the scene's)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--background", type=_background, metavar="GREY|R,G,B",
                   help="linear colour where no object is hit (default: the scene's, black)")
    r.add_argument("--variant", help="Mitsuba variant (default llvm_ad_rgb)")
    r.add_argument("-D", dest="define", action="append", type=_define, metavar="KEY=VALUE",
                   help="set a scene <default> parameter, like mitsuba -D")
    r.set_defaults(func=cmd_render)

    d = sub.add_parser("demo", help="render the paper's Fig. 4 (unedited, edited, two views)")
    d.add_argument("-o", "--output", default="demo.png")
    d.add_argument("--spp", type=_positive, default=16)
    d.add_argument("--size", type=_positive, default=256, help="pixels per panel side")
    d.add_argument("--variant")
    d.set_defaults(func=cmd_demo)

    c = sub.add_parser("doctor", help="print the variant, LLVM, threads and kernel cache")
    c.add_argument("--variant")
    c.set_defaults(func=cmd_doctor)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        import mi_shadeedit  # noqa: F401  (points drjit at a working LLVM first)

        args.func(args)
    except ShadeEditError as e:
        print(f"shadeedit: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("shadeedit: interrupted; nothing was written", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
