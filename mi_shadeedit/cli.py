"""The shadeedit command: render, render-sequence, edit, new, demo and doctor.

(``new`` writes a scene for your own mesh.)

Every user error is one line on stderr and exit status 2; no output file is written unless the
whole render succeeded (it is written to a temporary file and renamed). Ctrl-C exits with
status 130, SIGTERM while writing with 143; neither leaves a partial file.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import sys
import textwrap
import threading
from collections.abc import Iterator
from pathlib import Path

from .errors import ShadeEditError
from .fileio import (
    IMAGE_EXTENSIONS,
    Terminated,
    check_output,
    check_resolution,
    scene_inputs,
    sigterm_raises,
    write_image,
)
from .scenes_path import bundled_names, bundled_scene, resolve_input
from .values import MAX_SPP, mitsuba_message, number, one_line, parse_number

__all__ = ["IMAGE_EXTENSIONS", "build_parser", "demo_scene", "main", "write_image"]

#: Most samples per pixel the command accepts.
#: Names the command passes to Session itself, so not scene parameters for -D.
_RESERVED_DEFINES = ("variant", "shape", "mode", "scene_path")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit status 2), no usage block."""

    def error(self, message: str):
        hint = f"see {self.prog} --help"
        self.exit(2, f"shadeedit: error: {one_line(message)} ({hint})\n")


# ------------------------------------------------------------ argument types
def _argument(parse):
    """Wrap a parser so that a ShadeEditError becomes argparse's one-line message."""

    def wrapped(text: str):
        try:
            return parse(text)
        except ShadeEditError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    wrapped.__name__ = parse.__name__
    return wrapped


@_argument
def _resolution(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    if len(parts) != 2:
        raise ShadeEditError(f"expected WxH, e.g. 512x512, got {text!r}")
    w = parse_number(parts[0], "width", integer=True)
    h = parse_number(parts[1], "height", integer=True)
    return check_resolution(w, h)


_DEFINE_KEY = re.compile(r"[A-Za-z_][\w.-]*")


@_argument
def _define(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ShadeEditError(f"expected KEY=VALUE, got {text!r}")
    if not _DEFINE_KEY.fullmatch(key):
        raise ShadeEditError(f"parameter name must be letters, digits and _, got {key!r}")
    if key in _RESERVED_DEFINES:
        raise ShadeEditError(f"{key!r} is not a scene parameter; use --{key} instead of -D")
    if not value.strip():
        raise ShadeEditError(f"-D {key}= has no value (give one, or leave -D {key} out)")
    return key, value


@_argument
def _background(text: str):
    parts = text.split(",")
    if len(parts) not in (1, 3):
        raise ShadeEditError(f"expected GREY or R,G,B (finite, >= 0), got {text!r}")
    values = [parse_number(p, "background", lo=0) for p in parts]
    return values[0] if len(values) == 1 else values


@_argument
def _spp(text: str) -> int:
    return parse_number(text, "spp", lo=1, hi=MAX_SPP, integer=True)


@_argument
def _seed(text: str) -> int:
    return parse_number(text, "seed", lo=0, hi=2**32 - 1, integer=True)


@_argument
def _size(text: str) -> int:
    return parse_number(text, "size", lo=1, hi=4093, integer=True)  # four panels side by side


# -------------------------------------------------------------------- output
def _check_not_black(session, image, background) -> None:
    """A render with lights that is black everywhere is a broken scene, not a picture."""
    scene = getattr(session, "scene", None)
    if background is not None or scene is None or not len(scene.emitters()):
        return
    if not (image > 0).any():
        if not _sees_an_object(session):
            raise ShadeEditError(
                "the render is black everywhere: the camera sees no object (none in view, or"
                " every shape has no area); nothing was written")
        raise ShadeEditError(
            "the render is black everywhere although the scene has lights (check the light's"
            " direction and strength); nothing was written"
        )


def _sees_an_object(session) -> bool:
    """Whether any camera ray of the scene's own sensor hits a shape (one sample a pixel)."""
    import mitsuba as mi
    import numpy as np

    sensor = getattr(session, "sensor", None)
    if sensor is None:
        return True
    depth = mi.load_dict({"type": "aov", "aovs": "d:depth"})
    return bool((np.array(mi.render(session.scene, sensor=sensor, integrator=depth,
                                    spp=1)) > 0).any())


def _spp_for(session, spp: int | None) -> int | None:
    """``--spp``, else the scene's own sample count (checked: a scene may say 0)."""
    if spp is not None:
        return spp
    sensor = getattr(session, "sensor", None)
    if sensor is None:
        return None
    count = int(sensor.sampler().sample_count())
    return number(count, "the scene's sample count (spp)", lo=1, hi=MAX_SPP, integer=True)


@contextlib.contextmanager
def _quiet_mitsuba() -> Iterator[None]:
    """Mitsuba's warnings off while rendering: Ctrl-C would add its "winding down" line."""
    import mitsuba as mi

    logger = mi.logger() if hasattr(mi, "logger") else None
    if logger is None:
        yield
        return
    level = logger.log_level()
    logger.set_log_level(mi.LogLevel.Error)
    try:
        yield
    finally:
        logger.set_log_level(level)


def _edit_count(session) -> int:
    count = getattr(session, "edit_count", None)
    if count is None:
        count = len(session.edits)
    return int(count)


def check_given_once(params: dict, args) -> None:
    """Refuse ``-D width=``/``height=``/``spp=`` beside the option that sets the same thing
    (``--resolution``, ``--spp``): one of the two would win without a word."""
    for names, option in ((("width", "height"), "resolution"), (("spp",), "spp")):
        given = [name for name in names if name in params]
        if given and getattr(args, option, None) is not None:
            said = " and ".join(f"-D {name}=" for name in given)
            what = "image size" if option == "resolution" else "samples per pixel"
            raise ShadeEditError(f"both --{option} and {said} set the {what}; give one of them")


# ------------------------------------------------------------------ commands
def cmd_render(args) -> None:
    scene = resolve_input(args.scene, "scene file")
    edits = resolve_input(args.edits, "edit file") if args.edits else None
    inputs = [*scene_inputs(scene), *([edits] if edits else [])]
    out = check_output(args.output, inputs=inputs)

    from .session import Session

    params = dict(args.define or [])
    check_given_once(params, args)
    session = Session(scene, variant=args.variant, shape=args.shape, **params)
    if edits is not None:
        session.load_edits(edits)
    if args.resolution is None and hasattr(session, "resolution"):
        check_resolution(*session.resolution)
    with _quiet_mitsuba():
        image = session.render(spp=_spp_for(session, args.spp), resolution=args.resolution,
                               seed=args.seed, progress=True, background=args.background)
    _check_not_black(session, image, args.background)
    write_image(out, image)
    count = _edit_count(session)
    print(f"wrote {out} ({image.shape[1]}x{image.shape[0]}, {count} edit{'s' * (count != 1)})")


def demo_scene() -> Path:
    """Path of the paper's sphere scene: the installed copy, or the source tree's scenes/."""
    try:
        return bundled_scene("sphere.xml")
    except ShadeEditError:
        raise ShadeEditError("the demo scene sphere.xml is missing; reinstall mi_shadeedit") \
            from None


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

    out = check_output(args.output, inputs=scene_inputs(demo_scene()), example="demo")
    check_resolution(4 * args.size + 12, args.size)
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


# -------------------------------------------------------------------- parser
_RENDER_HELP = """\
Render a scene (optionally with an edit file) to an image, render.png unless -o says
otherwise. SCENE is any Mitsuba XML file, or the name of a bundled scene ({scenes}), usable
from any folder; the bundled edit files ({edits}) are found the same way. Shapes with a
shadeedit material (any mesh, and Mitsuba's sphere) take the edits; the rest render as usual.
Errors are one line on stderr with exit status 2; Ctrl-C exits with 130. Nothing is written
unless the whole render succeeded."""

_RENDER_EXAMPLE = """\
example:
  shadeedit render sphere --edits fig1_edits.json -D azimuth=40 --spp 64 -o edited.exr"""


def _bundled(suffix: str) -> str:
    names = [n.removesuffix(suffix) for n in bundled_names() if n.endswith(suffix)]
    return ", ".join(names) or "none installed"


def _add_render(sub) -> None:
    scenes = _bundled(".xml")
    r = sub.add_parser("render", help="render a scene, optionally with an edit file"
                                      " (writes render.png by default)",
                       description=textwrap.fill(" ".join(_RENDER_HELP.format(
                           scenes=scenes, edits=_bundled(".json")).split()), 88),
                       epilog=_RENDER_EXAMPLE,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("scene", help="any Mitsuba XML scene (shapes with a shadeedit material are"
                                 f" editable), or a bundled scene's name ({scenes})")
    r.add_argument("--edits", help="edit file (JSON, version 2 with shape ids; version 1 files"
                                   " still read)")
    r.add_argument("--shape", help="shape that a version 1 edit file (no shape ids) edits"
                                   " (default: the only editable one)")
    r.add_argument("-o", "--output", default="render.png",
                   help="output image: .png, .jpg or .jpeg (sRGB, 8-bit) or .exr (linear);"
                        " default: render.png in the current folder")
    r.add_argument("--spp", type=_spp, help=f"samples per pixel, 1 to {MAX_SPP} (default:"
                                            " the scene's)")
    r.add_argument("--resolution", type=_resolution, metavar="WxH",
                   help="image size, e.g. 512x512; at most 16384 a side and 2**26 pixels"
                        " (default: the scene's)")
    r.add_argument("--seed", type=_seed, default=0, help="random seed, 0 to 2**32-1"
                                                         " (default: 0)")
    r.add_argument("--background", type=_background, metavar="GREY|R,G,B",
                   help="linear colour where no object is hit (default: the scene's, black)")
    r.add_argument("--variant", help="Mitsuba variant (default: llvm_ad_rgb)")
    r.add_argument("-D", dest="define", action="append", type=_define, metavar="KEY=VALUE",
                   help="set a scene <default> parameter, like mitsuba -D (repeatable)")
    r.set_defaults(func=cmd_render)


@_argument
def _frame(text: str) -> int:
    return parse_number(text, "frame", integer=True)


@_argument
def _degrees(text: str) -> float:
    return parse_number(text, "degrees", lo=-36000, hi=36000)


@_argument
def _workers(text: str) -> int:
    return parse_number(text, "workers", lo=1, hi=1024, integer=True)


@_argument
def _fps(text: str) -> int:
    return parse_number(text, "fps", lo=1, hi=240, integer=True)


def _add_sequence(sub) -> None:
    from .animation.command import add_parser

    add_parser(sub, {"int": _frame, "degrees": _degrees, "spp": _spp, "seed": _seed,
                     "resolution": _resolution, "workers": _workers, "fps": _fps,
                     "define": _define})


@_argument
def _port(text: str) -> int:
    return parse_number(text, "port", lo=0, hi=65535, integer=True)


def cmd_edit(args) -> None:
    scene = resolve_input(args.scene, "scene file")
    edits = resolve_input(args.edits, "edit file") if args.edits else None

    from .session import Session
    from .ui.app import App, serve

    session = Session(scene, variant=args.variant, **dict(args.define or []))
    if edits is not None:
        session.load_edits(edits)
    stem = Path(args.scene).stem
    app = App(session, size=args.size_wh, spp=args.spp or 16, port=args.port,
              edits_path=edits or Path(f"{stem}.edits.json"),
              render_path=Path(f"{stem}.png"), title=Path(args.scene).name)
    serve(app, open_browser=not args.no_browser)


def _add_edit(sub) -> None:
    e = sub.add_parser("edit", help="edit a scene's shading in your browser (a local web app)",
                       description="Serve the editor on 127.0.0.1 and open it in the browser:"
                       " drag, orbit, tools, undo, save and load edit files, render to a file."
                       " Ctrl-C stops it (unsaved edits are saved first).")
    e.add_argument("scene", help="any Mitsuba XML scene with shadeedit materials, or a bundled"
                                 " scene's name")
    e.add_argument("--edits", help="edit file to start from (and save to)")
    e.add_argument("--size", dest="size_wh", type=_resolution, default=(512, 512),
                   metavar="WxH", help="the view's size in the page (default: 512x512)")
    e.add_argument("--spp", type=_spp, help="samples per pixel of a frame at rest"
                                            " (default: 16)")
    e.add_argument("--port", type=_port, default=0,
                   help="port on 127.0.0.1, 1 to 65535 (default 0: any free one)")
    e.add_argument("--no-browser", action="store_true", help="print the address only")
    e.add_argument("--variant", help="Mitsuba variant (default: llvm_ad_rgb)")
    e.add_argument("-D", dest="define", action="append", type=_define, metavar="KEY=VALUE",
                   help="set a scene <default> parameter, like mitsuba -D (repeatable)")
    e.set_defaults(func=cmd_edit)


def cmd_new(args) -> None:
    import shlex

    from .newscene import AZIMUTH, write_scene

    up = args.up or "z"
    count = write_scene(args.mesh, args.output, resolution=args.resolution, spp=args.spp,
                        up=up, force=args.force, variant=args.variant)
    shown = one_line(str(args.output))
    print(f"wrote {shown}: {one_line(Path(args.mesh).name)} ({count} vertices) with the"
          f" shadeedit material, a framed camera and a light; next:"
          f" shadeedit render {shlex.quote(shown)} -o out.png")
    # Which way a file's mesh stands and faces is not in the file: say what was assumed.
    guess = "" if args.up else " (lying on its side? many OBJ files are y-up: --up y)"
    print(f"  the mesh is taken as {up}-up{guess}; to see another side, render with"
          f" -D azimuth=DEGREES (default {AZIMUTH:g})")


_NEW_HELP = """Write a Mitsuba scene for your own mesh (PLY or OBJ): the shadeedit material on it, a
perspective camera framed on its bounds in a three-quarter view, a directional light from the
camera's upper left and a little ambient light. Every setting is a <default> that -D
overrides when rendering (azimuth, elevation, distance, fov, light, kd, ks, n, ...). The mesh
is named relative to the scene's folder, so keep them together."""


def _add_new(sub) -> None:
    n = sub.add_parser("new", help="write a scene for your own mesh (PLY or OBJ)",
                       description=textwrap.fill(" ".join(_NEW_HELP.split()), 88),
                       epilog="example:\n  shadeedit new bunny.obj -o bunny.xml --up y\n"
                              "  shadeedit render bunny.xml -o bunny.png",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    n.add_argument("mesh", help="the mesh file: .ply or .obj")
    n.add_argument("-o", "--output", default="scene.xml",
                   help="the scene file to write (.xml; default: scene.xml in the current"
                        " folder)")
    n.add_argument("--resolution", type=_resolution, default=(512, 512), metavar="WxH",
                   help="the scene's image size (default: 512x512)")
    n.add_argument("--spp", type=_spp, default=16,
                   help="the scene's samples per pixel (default: 16)")
    n.add_argument("--up", choices=("z", "y"), default=None,
                   help="the mesh file's up axis (default: z, as in the bundled scenes; many"
                        " OBJ files are y-up)")
    n.add_argument("--force", action="store_true", help="overwrite the scene file if it"
                                                        " exists")
    n.add_argument("--variant", help="Mitsuba variant (default: llvm_ad_rgb)")
    n.set_defaults(func=cmd_new)


def build_parser() -> argparse.ArgumentParser:
    """The ``shadeedit`` argument parser (one-line errors, exit status 2)."""
    from . import __version__

    p = _Parser(prog="shadeedit", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"shadeedit {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_render(sub)
    _add_sequence(sub)
    _add_edit(sub)
    _add_new(sub)

    d = sub.add_parser("demo", help="render the paper's Fig. 4 (unedited, edited, two views)"
                                    " to demo.png", description="Render the paper's Fig. 4"
                       " (unedited, edited, and the edit from two other views) side by side.")
    d.add_argument("-o", "--output", default="demo.png",
                   help="output image (default: demo.png in the current folder)")
    d.add_argument("--spp", type=_spp, default=16, help="samples per pixel (default: 16)")
    d.add_argument("--size", type=_size, default=256,
                   help="pixels per panel side, 1 to 4093 (default: 256)")
    d.add_argument("--variant", help="Mitsuba variant (default: llvm_ad_rgb)")
    d.set_defaults(func=cmd_demo)

    c = sub.add_parser("doctor", help="print the variant, LLVM, threads and kernel cache")
    c.add_argument("--variant", help="Mitsuba variant (default: llvm_ad_rgb)")
    c.set_defaults(func=cmd_doctor)
    return p


# ---------------------------------------------------------------------- main
def _signalled(e: BaseException) -> BaseException | None:
    """The KeyboardInterrupt or :class:`Terminated` that ``e`` wraps, if any (Dr.Jit re-raises
    a signal's exception from inside a custom operation as a RuntimeError caused by it)."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, (KeyboardInterrupt, Terminated)):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


def _fail(message: str, status: int = 2) -> int:
    print(f"shadeedit: {one_line(message)}", file=sys.stderr)
    return status


def _run(args) -> int:
    try:
        import mi_shadeedit  # noqa: F401  (points drjit at a working LLVM first)

        with sigterm_raises():  # SIGTERM: one line and status 143, like Ctrl-C
            args.func(args)
    except ShadeEditError as e:
        return _fail(f"error: {e}")
    except KeyboardInterrupt:
        return _fail(getattr(args, "interrupted", "interrupted; nothing was written"), 130)
    except Terminated:
        return _fail("terminated; nothing was written", 143)
    except MemoryError:
        return _fail("error: out of memory; try a smaller --resolution or --spp")
    except Exception as e:  # Mitsuba, Dr.Jit, the OS: one line, never a traceback
        signalled = _signalled(e)
        if isinstance(signalled, KeyboardInterrupt):
            return _fail(getattr(args, "interrupted", "interrupted; nothing was written"), 130)
        if isinstance(signalled, Terminated):
            return _fail("terminated; nothing was written", 143)
        if os.environ.get("SHADEEDIT_DEBUG"):
            raise
        return _fail(f"error: {mitsuba_message(e)}")
    return 0


#: Options whose value may start with a minus sign (argparse would take it for an option).
_SIGNED_OPTIONS = ("--spp", "--seed", "--resolution", "--background", "--size", "--orbit",
                   "--frames", "--rest", "--workers", "--fps")
_SIGNED_VALUE = re.compile(r"-[\d.]")


def _join_signed_values(argv: list[str]) -> list[str]:
    """``--seed -1`` -> ``--seed=-1``, so that the value reaches its range check."""
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok in _SIGNED_OPTIONS and i + 1 < len(argv) and _SIGNED_VALUE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
        else:
            out.append(tok)
            i += 1
    return out


# ------------------------------------------------------- Ctrl-C while starting
def _is_command() -> bool:
    """Whether this process is the ``shadeedit`` console script (not a test calling main)."""
    argv = getattr(sys, "argv", None) or [""]
    return os.path.basename(argv[0]).removesuffix(".exe") == "shadeedit"


def _interrupts(handler) -> None:
    """SIGINT's handler from now on, unless the caller had Ctrl-C ignored (``nohup``, ``&``)."""
    import signal

    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, handler)


def main(argv: list[str] | None = None) -> int:
    """Run the ``shadeedit`` command; returns the exit status.

    Argument errors exit through ``SystemExit(2)`` with one line on stderr, as argparse does.

    As the console script, Ctrl-C goes through three stages: while Python starts and the
    package imports Dr.Jit and Mitsuba, the start-up hook ``_0_shadeedit_interrupt.pth``
    (see setup.py) writes ``shadeedit: interrupted; nothing was written`` and exits with 130
    at once (an import cut short by KeyboardInterrupt printed a traceback, or aborted with a
    ``Fatal Python error``); once the command runs, KeyboardInterrupt, which each command
    handles (the same line and status, partial files removed); once it is done, nothing, so
    that the exit finishes and keeps its status.
    """
    import signal

    command = argv is None and _is_command()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_join_signed_values(argv))
    if command:
        from .errors import sigint_handler

        _interrupts(sigint_handler)
    status = _run(args)
    if command:
        _interrupts(signal.SIG_IGN)  # done: what was written stays written
    return status


if __name__ == "__main__":
    sys.exit(main())
