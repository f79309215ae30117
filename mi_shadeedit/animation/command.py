"""``shadeedit render-sequence``: a shot's frames to numbered files, here or on a cluster.

Every user error is one line and exit status 2 (through the ``shadeedit`` command's handler);
Ctrl-C keeps the finished frames (a run again resumes after them).
"""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

from ..errors import ShadeEditError
from ..values import one_line, parse_number

__all__ = ["add_parser", "parse_frames"]

HELP = """Render an animated shot to numbered frame files: moving meshes (one PLY or OBJ per
frame, the scene's mesh being the pose the edits were made on), edits with keyframes (an edit
file of version 3), and a camera path (a turntable or keyed cameras). Frames are written
atomically; a run again skips the frames already written. With --workers or --address the
frames are rendered by the workers of a Dask cluster (a local one by default)."""

EXAMPLE = """\
example (the bundled animated scene; its files are found from any folder):
  shadeedit render-sequence figure --meshes 'meshes/figure/body_####.ply' \\
      --edits figure_edits.json --orbit 60 -o shot/frame_####.png --preview shot.gif"""


def parse_frames(text: str) -> list[int]:
    """``A:B`` (both included), ``A:B:STEP`` or one frame ``A``."""
    parts = text.split(":")
    if not 1 <= len(parts) <= 3 or not all(p.strip() for p in parts):
        raise ShadeEditError(f"--frames {one_line(text)}: write FIRST:LAST (both included),"
                             " FIRST:LAST:STEP or one frame, e.g. 0:23")
    a = parse_number(parts[0], "--frames first frame", integer=True)
    b = parse_number(parts[1], "--frames last frame", integer=True) if len(parts) > 1 else a
    step = parse_number(parts[2], "--frames step", lo=1, integer=True) if len(parts) == 3 else 1
    if b < a:
        raise ShadeEditError(f"--frames {one_line(text)}: the last frame {b} comes before the"
                             f" first {a}")
    if (b - a) // step >= 1_000_000:
        raise ShadeEditError(f"--frames {one_line(text)}: more than a million frames")
    return list(range(a, b + 1, step))


def _meshes(values) -> tuple:
    out = []
    for v in values or []:
        shape, sep, pattern = v.partition("=")
        if not sep or "/" in shape or "#" in shape or "{" in shape:
            shape, pattern = None, v
        out.append((shape or None, pattern))
    return tuple(out)


def cmd_render_sequence(args) -> None:
    from ..cli import _quiet_mitsuba, _spp_for, check_given_once
    from ..scenes_path import resolve_input
    from .output import render_sequence
    from .spec import ShotSpec

    scene = resolve_input(args.scene, "scene file")
    edits = resolve_input(args.edits, "edit file") if args.edits else None
    camera = resolve_input(args.camera, "camera path file") if args.camera else None
    params = dict(args.define or [])
    check_given_once(params, args)
    if args.resolution is not None:
        params["width"], params["height"] = args.resolution
    frames = None if args.frames is None else tuple(parse_frames(args.frames))
    if args.workers is not None and args.address is not None:
        raise ShadeEditError("give --workers (a local cluster) or --address (a running one),"
                             " not both")
    spec = ShotSpec(str(scene), tuple(params.items()), args.variant,
                    None if edits is None else str(edits), _meshes(args.meshes), frames,
                    args.orbit, None if camera is None else str(camera), args.rest)
    # Everything checked here, in one process, before any frame renders or worker starts.
    shot = spec.build()
    spp = _spp_for(shot.session, args.spp)
    farm = args.workers is not None or args.address is not None
    # The optional packages too: a missing one is said now, not after the frames.
    if args.preview:
        from ..fileio import check_output
        from .preview import check_writer

        check_output(args.preview, kinds=(".gif", ".mp4"), what="--preview")
        check_writer(args.preview)
    if args.usd:
        from ..fileio import check_output
        from .usd import _usd_modules

        check_output(args.usd, kinds=(".usd", ".usda", ".usdc"), what="--usd")
        _usd_modules()
    if args.export:
        from .sequence import frame_pattern

        frame_pattern(args.export, "--export")
    try:
        with _quiet_mitsuba():
            result = render_sequence(spec if farm else shot, args.output, spp=spp,
                                     seed=args.seed, resume=not args.no_resume,
                                     workers=args.workers, address=args.address)
    except BaseException as e:
        from ..cli import _signalled

        # Ctrl-C, also as Dr.Jit re-raises it from inside a render: say what is kept.
        if isinstance(_signalled(e), KeyboardInterrupt):
            from .sequence import frame_pattern

            name, _, _ = frame_pattern(args.output, "output")
            done = sum(Path(name(f)).is_file() for f in shot.frames)
            args.interrupted = (f"interrupted; {done} finished frame{'s' * (done != 1)} kept"
                                " (run again to resume)")
        raise
    print(f"wrote {one_line(args.output)}: {result}")
    if args.preview:
        from .preview import write_preview

        write_preview([result.paths[f] for f in sorted(result.paths)], args.preview,
                      fps=args.fps)
        print(f"wrote {one_line(args.preview)} ({len(result.paths)} frames, {args.fps} fps)")
    # A run again (resume) rewrites these only if frames were rendered now, or they are gone.
    again = not args.no_resume and not result.rendered
    if args.usd:
        from .usd import bake_usd

        if again and Path(args.usd).is_file():
            print(f"{one_line(args.usd)} is there already (--no-resume writes it again)")
        else:
            bake_usd(shot, args.usd)
            print(f"wrote {one_line(args.usd)} ({len(shot.frames)} time samples)")
    if args.export:
        from .sequence import frame_pattern
        from .usd import export_frames

        name, _, _ = frame_pattern(args.export, "--export")
        todo = [f for f in shot.frames if args.no_resume or not Path(name(f)).is_file()]
        if todo:
            written = export_frames(shot, args.export, frames=todo)
            print(f"wrote {one_line(args.export)} ({len(written)} mesh files)")
        else:
            print(f"{one_line(args.export)}: every frame's mesh is there already")


def add_parser(sub, types) -> None:
    """Add ``render-sequence`` to the ``shadeedit`` subcommands (``types``: the command's
    argument parsers: spp, seed, resolution, define)."""
    r = sub.add_parser("render-sequence", help="render an animated shot to numbered frames"
                                               " (moving meshes, keyed edits, camera paths)",
                       description=textwrap.fill(" ".join(HELP.split()), 88),
                       epilog=EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("scene", help="a Mitsuba XML scene with shadeedit materials (its meshes:"
                                 " the rest poses)")
    r.add_argument("-o", "--output", default="frames/frame_####.png",
                   help="frame files, the frame number as #### (or {frame:04d}, %%04d):"
                        " .png, .jpg or .exr (default: frames/frame_####.png)")
    r.add_argument("--meshes", action="append", metavar="[SHAPE=]PATTERN",
                   help="a moving mesh's files, one per frame, e.g. 'frames/body_####.ply'"
                        " (SHAPE=: another shape than the default one; repeatable)")
    r.add_argument("--frames", metavar="FIRST:LAST[:STEP]",
                   help="frames to render: FIRST:LAST (both included), FIRST:LAST:STEP, or"
                        " one frame (default: every frame of the mesh files; without them,"
                        " frame 0)")
    r.add_argument("--rest", type=types["int"], metavar="FRAME",
                   help="the frame whose pose is the scene's mesh (default: the first)")
    r.add_argument("--edits", help="edit file (keys in a version 3 file animate the edits)")
    camera = r.add_mutually_exclusive_group()
    camera.add_argument("--orbit", type=types["degrees"], metavar="DEGREES",
                        help="a turntable: turn the camera by DEGREES over the shot")
    camera.add_argument("--camera", metavar="FILE",
                        help="a camera path: JSON keys of origin, target and up per frame")
    r.add_argument("--spp", type=types["spp"], help="samples per pixel (default: the scene's)")
    r.add_argument("--seed", type=types["seed"], default=0,
                   help="the shot's seed; frame F renders with seed + F (default: 0)")
    r.add_argument("--resolution", type=types["resolution"], metavar="WxH",
                   help="image size (default: the scene's)")
    r.add_argument("--no-resume", action="store_true",
                   help="render every frame again (default: skip frames already written)")
    r.add_argument("--workers", type=types["workers"], metavar="N",
                   help="render on a local Dask cluster of N worker processes")
    r.add_argument("--address", metavar="ADDRESS",
                   help="render on the Dask cluster whose scheduler is at ADDRESS"
                        " (e.g. tcp://10.0.0.5:8786)")
    r.add_argument("--preview", metavar="FILE", help="also write a preview: .gif or .mp4")
    r.add_argument("--fps", type=types["fps"], default=12,
                   help="the preview's frames per second (default: 12; a --usd file keeps 24"
                        " time codes a second, one per frame)")
    r.add_argument("--usd", metavar="FILE",
                   help="also bake the edited mesh to USD (.usd, .usda, .usdc): points and"
                        " edited normals as time samples")
    r.add_argument("--export", metavar="PATTERN",
                   help="also write the edited mesh of every frame: .ply, .glb or .gltf, e.g."
                        " 'baked/body_####.ply'")
    r.add_argument("--variant", help="Mitsuba variant (default: llvm_ad_rgb)")
    r.add_argument("-D", dest="define", action="append", type=types["define"],
                   metavar="KEY=VALUE", help="set a scene <default> parameter (repeatable)")
    r.set_defaults(func=cmd_render_sequence)
