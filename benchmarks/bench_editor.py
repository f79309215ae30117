"""Editor: a pointer move in the editor -> the frame it sends (Python's side).

What the browser adds on top (input, websocket, pacing, decoding, painting) is measured by
``bench_browser`` ("editor in browser"), next to this row.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from mi_shadeedit import register

from .bench_edit_render import pointer_path
from .core import Config, Row, benchmark
from .scenes import SPHERE_XML
from .timing import KernelLog, interleaved, median

NAME = "editor"


def kernel_step(size: int, repeats: int, warm: KernelLog | None = None,
                timed: KernelLog | None = None) -> dict:
    """Time the kernel's side of a pointer move in a ``size`` x ``size`` editor.

    A step is what the editor runs per move: ``handle_event(pointer_move)``, ``get_frame``
    (which applies the newest move: pick, the drag's preview; then the first pass, 1 spp at
    the view's resolution, to sRGB bytes) and the frame message of its changed rectangle (what
    the direct link and the app send). The baseline is the same frame without the move (the
    progressive frame started over, drawn and sent).
    Returns the runs of both, the editor and the pointer seed.
    """
    register()
    from mi_shadeedit.ui.core import warm_up
    from mi_shadeedit.ui.transport import raw_frame
    from mi_shadeedit.widget import Editor

    editor = Editor(SPHERE_XML, size=(size, size))
    warm_up(editor)  # as the editor does while the page shows its first frames
    editor.progressive.prepare()
    last = [None]
    seed = int.from_bytes(os.urandom(4), "little")  # new positions every run (see pointer_path)
    path = pointer_path(size, 2 + repeats, seed)
    editor.handle_event({"event_type": "pointer_down", "x": 0.55 * size, "y": 0.45 * size,
                         "button": 1, "modifiers": ()})

    def send(frame) -> None:
        assert frame is not None
        rgba = editor.progressive.frame
        raw_frame(last[0], rgba, {"type": "frame"})
        last[0] = rgba

    def step(i: int) -> None:
        x, y = path[i + 1]
        editor.handle_event({"event_type": "pointer_move", "x": x, "y": y, "button": 1,
                             "modifiers": ()})
        send(editor.get_frame())

    def frame(i: int) -> None:
        editor._changed()  # the view "changed": the next frame is a first pass again
        send(editor.get_frame())

    with warm or contextlib.nullcontext():
        step(0)
        frame(0)
    with timed or contextlib.nullcontext():
        steps, frames = interleaved([lambda i: step(1 + i), frame], repeats, warmup=0)
    return {"steps": steps, "frames": frames, "editor": editor, "pointer_seed": seed}


@benchmark(NAME, order=35)
def run(cfg: Config) -> Iterator[Row]:
    """pointer move -> the frame message in the editor; baseline: the frame alone."""
    size = cfg.pick(384, 48)
    warm, timed = KernelLog(), KernelLog()
    r = kernel_step(size, cfg.repeats, warm, timed)
    editor, steps, frames = r["editor"], r["steps"], r["frames"]
    t, t_frame = median(steps), median(frames)
    w, h = editor.frame_resolution(True)
    yield Row(
        NAME,
        f"pointer move {size}x{size} view ({w}x{h} frames, {editor.drag_spp} spp, raw)",
        "ms",
        t,
        steps,
        baseline="the same frame alone",
        baseline_value=t_frame,
        baseline_runs=frames,
        ratio=1e3 / t,
        ratio_label="frames per second while dragging",
        target="state it; 0 kernels compiled",
        met=timed.compiled == 0,
        info={
            "vertices": len(editor.session.editable().rest),
            "pointer_seed": r["pointer_seed"],
            "step": "handle_event(pointer_move); get_frame (pick, DragInProgress.preview,"
                    " a 1 spp re-shaded pass at the view's resolution, sRGB bytes); the"
                    " changed rectangle's frame message",
            "warmup_kernels": warm.summary(),
            "timed_kernels": timed.summary(),
        },
    )
