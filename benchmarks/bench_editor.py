"""Editor: a pointer move in the Jupyter widget -> the frame it sends (what a user waits for)."""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Iterator

from mi_shadeedit import register

from .bench_edit_render import pointer_path
from .core import Config, Row, benchmark
from .scenes import SPHERE_XML
from .timing import KernelLog, interleaved, median

NAME = "editor"


@benchmark(NAME, order=35)
def run(cfg: Config) -> Iterator[Row]:
    """pointer move -> encoded frame in the jupyter_rfb widget; baseline: the frame alone."""
    register()
    from jupyter_rfb._utils import array2compressed

    from mi_shadeedit.widget import Editor

    size = cfg.pick(384, 48)
    with contextlib.redirect_stdout(io.StringIO()):  # jupyter_rfb displays an output area
        editor = Editor(SPHERE_XML, size=(size, size))
    seed = int.from_bytes(os.urandom(4), "little")  # new positions every run (see pointer_path)
    path = pointer_path(size, 2 + cfg.repeats, seed)
    editor.handle_event({"event_type": "pointer_down", "x": 0.55 * size, "y": 0.45 * size,
                         "button": 1, "modifiers": ()})

    def send(frame) -> None:
        array2compressed(frame, editor.quality)  # JPEG while dragging, as the widget sends

    def step(i: int) -> None:
        x, y = path[i + 1]
        editor.handle_event({"event_type": "pointer_move", "x": x, "y": y, "button": 1,
                             "modifiers": ()})
        send(editor.get_frame())

    def frame(i: int) -> None:
        send(editor.get_frame())

    with KernelLog() as warm:
        step(0)
        frame(0)
    with KernelLog() as timed:
        steps, frames = interleaved([lambda i: step(1 + i), frame], cfg.repeats, warmup=0)
    t, t_frame = median(steps), median(frames)
    w, h = editor.frame_resolution(True)
    yield Row(
        NAME,
        f"pointer move {size}x{size} widget ({w}x{h} frames, {editor.drag_spp} spp, JPEG)",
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
            "vertices": len(editor.session.rest),
            "pointer_seed": seed,
            "step": "handle_event(pointer_move): pick, Edits.discard, Session.drag; get_frame;"
                    " JPEG encoding",
            "warmup_kernels": warm.summary(),
            "timed_kernels": timed.summary(),
        },
    )
