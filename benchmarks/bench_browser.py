"""The editor in a real browser: pointer move -> new pixels on the page (headless Chromium).

The kernel-side benchmark (``bench_editor``) times a move and its frame inside Python; what a
user waits for also includes the browser's input pipeline, the socket to Python and back, the
frame pacing and the page painting the frame. This module drives the real thing, in both
front ends: the standalone app (``shadeedit edit``) and the widget in JupyterLab, with
headless Chromium (Playwright) and a mouse drag paced like a user's hand (60 moves a second,
starting on the highlight as the button goes down).

How latency is measured, on the page's own clock (``performance.now()``):

- the page records every ``pointermove`` and ``pointerdown`` on the editor's canvas: its
  ``timeStamp`` (when the input reached the page) and its position;
- every frame Python sends says which event it shows (its header's ``xy`` and ``t``: the
  newest pointer event applied before it was drawn) and how long Python took to draw it;
- the page records, for every frame it puts on the canvas, the animation frame after it (the
  frame in which it is painted).

The latency of a move is the time from its ``timeStamp`` to the first painted frame that shows
it or a later move. Every move counts, also those coalesced into a later frame, and every move
of the drag, its start included. The first frame of a drag is timed from the pointer-down.

The same harness drives ``tests/test_browser.py``. Needs Chromium (``apt-get install chromium``,
or ``MI_SHADEEDIT_CHROMIUM``), JupyterLab and Playwright (the test extra).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from .core import Config, Row, benchmark

NAME = "editor in browser"
TOKEN = "shadeedit-bench"
CHROMIUM_FLAGS = [  # the closed network refuses Chromium's background connections
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
#: Targets of issue 13: a move shows up within two frames of a 60 Hz screen (>= 30 fps).
TARGET_MS = 33.0
TARGET_P90_MS = 50.0
TARGET_FIRST_MS = 50.0
TARGET_SESSION_FIRST_MS = 200.0
#: Pointer moves per second while dragging (a user's hand on a 60 Hz screen).
MOVE_HZ = 60.0
#: The editor's canvas on the page (both front ends).
CANVAS = "canvas.se-frame"

#: Installed in the page before anything else runs (Playwright's add_init_script).
PAGE_LOG_JS = r"""
(() => {
  const log = window.__shadeeditLog = { moves: [], downs: [], shown: [], errors: [] }
  const isView = (el) => el && el.classList && el.classList.contains('se-frame')
  window.addEventListener('pointermove', (ev) => {
    if (isView(ev.target)) {
      log.moves.push([ev.timeStamp, performance.now(), ev.offsetX, ev.offsetY, ev.buttons])
    }
  }, true)
  window.addEventListener('pointerdown', (ev) => {
    if (isView(ev.target)) { log.downs.push([ev.timeStamp, ev.offsetX, ev.offsetY]) }
  }, true)
  // A frame is on the canvas ('shadeedit-frame'); it is painted in the next animation frame.
  document.addEventListener('shadeedit-frame', (ev) => {
    const h = ev.detail
    const t = performance.now()
    requestAnimationFrame(() => log.shown.push({
      put: t, painted: performance.now(), index: h.index, xy: h.xy, spp: h.spp,
      size: [h.frame_width, h.frame_height], format: h.format, arrived: h.arrived,
      draw_ms: h.draw_ms }))
  }, true)
  window.addEventListener('error', (ev) => log.errors.push(String(ev.message)))
})()
"""


def chromium() -> str | None:
    """The Chromium to drive: ``MI_SHADEEDIT_CHROMIUM`` or ``chromium`` on the PATH."""
    return os.environ.get("MI_SHADEEDIT_CHROMIUM") or shutil.which("chromium")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def jupyter_lab(root: Path, timeout: float = 120.0) -> Iterator[str]:
    """A JupyterLab server on localhost serving ``root``, with its own empty configuration.

    Yields its base URL. Raises RuntimeError (with the server's log) if it does not start.
    """
    root = Path(root)
    env = {**os.environ, **{k: str(root / ".jupyter" / d) for k, d in [
        ("JUPYTER_CONFIG_DIR", "cfg"), ("JUPYTER_DATA_DIR", "data"),
        ("JUPYTER_RUNTIME_DIR", "run"), ("JUPYTERLAB_SETTINGS_DIR", "settings"),
        ("JUPYTERLAB_WORKSPACES_DIR", "workspaces")]}}
    port = _free_port()
    log_path = root / ".jupyter" / "server.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log:
        server = subprocess.Popen(
            [sys.executable, "-m", "jupyter", "lab", "--no-browser", "--allow-root",
             "--ip=127.0.0.1", f"--port={port}", f"--ServerApp.token={TOKEN}",
             f"--ServerApp.root_dir={root}", "--LabApp.news_url="],
            env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + timeout
            while True:
                try:
                    socket.create_connection(("127.0.0.1", port), 0.2).close()
                    break
                except OSError:
                    if server.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError(
                            f"JupyterLab did not start:\n{log_path.read_text()}") from None
                    time.sleep(0.1)
            yield f"http://127.0.0.1:{port}"
        finally:
            server.terminate()
            try:
                server.wait(30)
            except subprocess.TimeoutExpired:
                server.kill()


def write_notebook(path: Path, cells: list[str]) -> None:
    """A notebook of code cells (Python 3 kernel), not yet run."""
    Path(path).write_text(json.dumps({
        "cells": [{"cell_type": "code", "execution_count": None, "id": f"c{i}", "metadata": {},
                   "outputs": [], "source": src} for i, src in enumerate(cells)],
        "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python",
                                    "name": "python3"}},
        "nbformat": 4, "nbformat_minor": 5,
    }))


def editor_cells(scene: Path, size: int, prelude: str = "", factory: str = "se.Editor",
                 **editor_kw) -> list[str]:
    """Cell 0 makes and shows ``editor``; ``prelude`` runs first; ``factory`` is the
    expression of the editor's class."""
    args = "".join(f", {k}={v!r}" for k, v in editor_kw.items())
    return [f"import mi_shadeedit as se\n{prelude}\n"
            f"editor = {factory}({str(scene)!r}, size=({size}, {size}){args})\n"
            f"editor"]


def run_cell(page, index: int) -> None:
    """Run the notebook's cell ``index`` as a user does (click into it, Shift+Enter)."""
    page.locator(".jp-Notebook .jp-Cell").nth(index).locator(".cm-content").click()
    page.keyboard.press("Shift+Enter")


def open_notebook(page, url: str, name: str, timeout_ms: int = 120_000):
    """Open notebook ``name``, wait for the kernel, run cell 0 and return the editor's canvas
    once it shows a frame."""
    # reset: a fresh workspace, so no notebook of an earlier run is restored beside it.
    page.goto(f"{url}/lab/tree/{name}?token={TOKEN}&reset")
    page.locator(".jp-Notebook .jp-Cell").first.wait_for(timeout=timeout_ms)
    # The kernel is up when the status bar says so (JupyterLab 4: "... | Idle").
    page.wait_for_function("document.body.innerText.includes('| Idle')", timeout=timeout_ms)
    run_cell(page, 0)
    return _first_frame(page, timeout_ms)


def _first_frame(page, timeout_ms: int):
    view = page.wait_for_selector(CANVAS, timeout=timeout_ms)
    page.wait_for_function("window.__shadeeditLog.shown.length > 0", timeout=timeout_ms)
    view.scroll_into_view_if_needed()
    return view


@contextlib.contextmanager
def editor_app(scene: Path, size: int, workdir: Path, spp: int = 16,
               timeout: float = 120.0) -> Iterator[str]:
    """``shadeedit edit SCENE`` in a process of its own (in ``workdir``); yields the page's
    address. Stopped with Ctrl-C (SIGINT) as a user would."""
    log_path = Path(workdir) / "app.log"
    with open(log_path, "w") as log:
        app = subprocess.Popen(
            [sys.executable, "-m", "mi_shadeedit.cli", "edit", str(scene), "--no-browser",
             "--size", f"{size}x{size}", "--spp", str(spp)],
            cwd=workdir, stdout=subprocess.PIPE, stderr=log, text=True)
        try:
            deadline = time.monotonic() + timeout
            url = None
            while url is None:
                line = app.stdout.readline()
                match = re.search(r"(http://127\.0\.0\.1:\d+/\?token=[0-9a-f]+)", line)
                if match:
                    url = match.group(1)
                elif not line or time.monotonic() > deadline:
                    raise RuntimeError(f"shadeedit edit did not start:\n{log_path.read_text()}")
            yield url
        finally:
            app.send_signal(signal.SIGINT)
            try:
                app.wait(30)
            except subprocess.TimeoutExpired:
                app.kill()


def open_app(page, url: str, timeout_ms: int = 120_000):
    """Open the app's page; returns its canvas once it shows a frame."""
    page.goto(url)
    return _first_frame(page, timeout_ms)


@contextlib.contextmanager
def busy_core(enabled: bool = True) -> Iterator[None]:
    """Another process keeping one core busy meanwhile (a build, a second notebook)."""
    if not enabled:
        yield
        return
    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield
    finally:
        spin.kill()
        spin.wait()


def wait_for_file(path: Path, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not Path(path).exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path} was not written within {timeout:.0f} s")
        time.sleep(0.05)


def paced_moves(page, points, hz: float = MOVE_HZ) -> float:
    """Move the mouse through page positions ``points``, one every 1/hz s; returns seconds."""
    start = time.perf_counter()
    for i, (x, y) in enumerate(points):
        wait = start + i / hz - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        page.mouse.move(x, y)
    return time.perf_counter() - start


def drag_path(grab, drop, steps: int, loops: float = 0.0, radius: float = 0.0):
    """``steps`` widget positions from ``grab`` to ``drop`` (a straight line, or with ``loops``
    turns of a circle of ``radius`` px around it), every one different from the others."""
    out = []
    for i in range(1, steps + 1):
        s = i / steps
        a = 2 * math.pi * loops * s
        out.append((grab[0] + (drop[0] - grab[0]) * s + radius * math.sin(a),
                    grab[1] + (drop[1] - grab[1]) * s + radius * (1 - math.cos(a))))
    return out


def page_log(page) -> dict:
    return page.evaluate("window.__shadeeditLog")


def analyse(log: dict, t_down: float, t1: float) -> dict:
    """Latency of every pointer move of one drag: its button went down at page time
    ``t_down`` (the pointerdown's timeStamp), its last move was at ``t1``.

    Returns the per-move latencies (ms: move -> the first painted frame showing it or a later
    move), the first frame's time after the pointer-down, the frames painted meanwhile, and
    per frame its hops (input -> arrives on the page, of which drawing in Python; arrives ->
    painted).
    """
    moves = [m for m in log["moves"] if t_down <= m[0] <= t1 and m[4] & 1]

    def move_of(xy) -> int:
        """Index (into ``moves``) of the newest move at position ``xy``; -1 if none."""
        if not xy:
            return -1
        for j in range(len(moves) - 1, -1, -1):
            if abs(moves[j][2] - xy[0]) < 1e-3 and abs(moves[j][3] - xy[1]) < 1e-3:
                return j
        return -1

    shown = []
    for s in log["shown"]:
        if s["painted"] < t_down:
            continue
        shown.append({**s, "move": move_of(s.get("xy"))})
    during = [s for s in shown if s["move"] >= 0 and s["painted"] <= t1 + 1e-9]
    per_move, unanswered = [], 0
    for i, m in enumerate(moves):
        t = [s["painted"] for s in shown if s["move"] >= i and s["painted"] >= m[0]]
        if t:
            per_move.append(min(t) - m[0])
        else:
            unanswered += 1
    first = [s["painted"] for s in shown if s["move"] >= 0]
    hops = [[s["arrived"] - moves[s["move"]][0], s["draw_ms"], s["painted"] - s["arrived"]]
            for s in during if isinstance(s.get("arrived"), (int, float))
            and isinstance(s.get("draw_ms"), (int, float))]
    return {
        "moves": len(moves),
        "unanswered": unanswered,
        "per_move_ms": per_move,
        "per_frame_ms": [s["painted"] - moves[s["move"]][0] for s in during],
        "first_frame_ms": [min(first) - t_down] if first else [],
        "frames_during_drag": len({s["index"] for s in during}),
        "distinct_positions_shown": len({s["move"] for s in during}),
        "frame_sizes": sorted({tuple(s["size"]) for s in during}),
        "formats": sorted({s["format"] for s in during}),
        "drag_seconds": (t1 - t_down) / 1e3,
        "hops_ms": hops,
    }


def drag(page, box, grab, drop, steps: int, loops: float = 0.0, radius: float = 0.0,
         rest: float = 0.0) -> tuple[float, float]:
    """One drag as a hand makes it: the button goes down on ``grab`` and the pointer moves
    at once, ``steps`` moves at :data:`MOVE_HZ` to ``drop`` (``rest`` s held there before
    the release). Returns the page times (pointer-down, last move)."""
    page.mouse.move(box["x"] + grab[0], box["y"] + grab[1])
    n_downs = page.evaluate("window.__shadeeditLog.downs.length")
    page.mouse.down()
    path = drag_path(grab, drop, steps, loops=loops, radius=radius)
    time.sleep(1 / MOVE_HZ)
    paced_moves(page, [(box["x"] + x, box["y"] + y) for x, y in path])
    t1 = page.evaluate("performance.now()")
    time.sleep(rest)
    page.mouse.up()
    t_down = page.evaluate(f"window.__shadeeditLog.downs[{n_downs}][0]")
    return t_down, t1


def launch(playwright):
    path = chromium()
    if not path:
        raise RuntimeError("the browser benchmark needs Chromium: apt-get install chromium"
                           " (or set MI_SHADEEDIT_CHROMIUM)")
    return playwright.chromium.launch(executable_path=path, headless=True, args=CHROMIUM_FLAGS)


def measure(front: str, scene: Path, size: int = 384, drags: int = 4, steps: int = 60,
            editor_kw: dict | None = None, workdir: Path | None = None, prelude: str = "",
            busy: bool = False) -> dict:
    """Open the editor (``front``: "app" or "lab") in Chromium and make ``drags`` drags of
    ``steps`` moves each at :data:`MOVE_HZ`; the first is the session's first.

    Returns :func:`analyse`'s figures over drags 2.. (each with its start), and those of the
    session's first drag apart (``session_first``).
    """
    from playwright.sync_api import sync_playwright

    with contextlib.ExitStack() as stack:
        root = Path(workdir or stack.enter_context(tempfile.TemporaryDirectory()))
        if front == "app":
            url = stack.enter_context(editor_app(scene, size, root,
                                                 **(editor_kw or {})))
        else:
            write_notebook(root / "bench.ipynb", editor_cells(
                scene, size, prelude=prelude, **(editor_kw or {})))
            url = stack.enter_context(jupyter_lab(root))
        p = stack.enter_context(sync_playwright())
        browser = launch(p)
        stack.callback(browser.close)
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.add_init_script(PAGE_LOG_JS)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        view = open_app(page, url) if front == "app" else open_notebook(page, url,
                                                                         "bench.ipynb")
        time.sleep(2.0)  # the first frames, the finished frame
        view.scroll_into_view_if_needed()
        box = view.bounding_box()
        if box["y"] < 0 or box["y"] + box["height"] > page.viewport_size["height"]:
            raise RuntimeError(f"the editor is not inside the page's viewport: {box}")
        windows = []
        with busy_core(busy):
            for _ in range(drags):
                grab = (0.36 * size, 0.36 * size)  # on the highlight of scenes/sphere.xml
                drop = (0.52 * size, 0.47 * size)
                windows.append(drag(page, box, grab, drop, steps, loops=1.0,
                                    radius=0.06 * size, rest=0.3))
                time.sleep(1.0)
                page.keyboard.press("Control+z")  # every drag starts from the same scene
                time.sleep(0.7)
        log = page_log(page)
    parts = [analyse(log, t0, t1) for t0, t1 in windows]
    out = _merge(parts[1:])
    out["session_first"] = parts[0]
    out["page_errors"] = errors + log["errors"]
    return out


def _merge(parts: list[dict]) -> dict:
    out = {k: sum((p[k] for p in parts), []) for k in
           ("per_move_ms", "per_frame_ms", "first_frame_ms", "hops_ms")}
    out.update({k: sum(p[k] for p in parts) for k in
                ("moves", "unanswered", "frames_during_drag", "distinct_positions_shown",
                 "drag_seconds")})
    out["frame_sizes"] = sorted({s for p in parts for s in p["frame_sizes"]})
    out["formats"] = sorted({s for p in parts for s in p["formats"]})
    return out


def _median(xs) -> float:
    return statistics.median(xs) if xs else float("nan")


def _p90(xs) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(math.ceil(0.9 * len(xs))) - 1)] if xs else float("nan")


#: The hops of a frame's latency (see :func:`analyse`).
HOPS = ("input -> frame on the page", "of which Python draws", "arrived -> painted")


def breakdown(m: dict) -> dict:
    """Median of each hop of the frames painted while dragging (ms)."""
    rows = m.get("hops_ms") or []
    return {h: _median([r[i] for r in rows]) for i, h in enumerate(HOPS)} if rows else {}


def figures(m: dict) -> dict:
    """The issue's figures of a measurement (ms, fps)."""
    first = m["session_first"]
    return {"median_ms": _median(m["per_move_ms"]), "p90_ms": _p90(m["per_move_ms"]),
            "fps": m["frames_during_drag"] / max(m["drag_seconds"], 1e-9),
            "first_frame_ms": _median(m["first_frame_ms"]),
            "session_first_frame_ms": _median(first["first_frame_ms"]),
            "session_first_median_ms": _median(first["per_move_ms"])}


def summary(m: dict) -> str:
    f = figures(m) if "session_first" in m else None
    fps = m["frames_during_drag"] / max(m["drag_seconds"], 1e-9)
    text = (f"per move median {_median(m['per_move_ms']):.1f} ms, p90 "
            f"{_p90(m['per_move_ms']):.1f} ms, {m['frames_during_drag']} frames in "
            f"{m['drag_seconds']:.2f} s ({fps:.1f} fps), first frame "
            f"{_median(m['first_frame_ms']):.0f} ms after the pointer-down, {m['moves']} moves "
            f"({m['unanswered']} unanswered), sizes {m['frame_sizes']}")
    if f:
        text += f"; the session's first drag: first frame {f['session_first_frame_ms']:.0f} ms"
    return text


@benchmark(NAME, order=36)
def run(cfg: Config) -> Iterator[Row]:
    """pointer move -> pixels on the page (the app and JupyterLab, Chromium)."""
    if cfg.smoke:  # a browser and a server take ~15 s; tests/test_browser.py runs the harness
        print("  skipped in a smoke run (tests/test_browser.py runs the same harness)")
        return
    try:
        import playwright  # noqa: F401
    except ImportError:
        print("  skipped: needs playwright and jupyterlab (the test extra)")
        return
    if chromium() is None:
        print("  skipped: needs Chromium (apt-get install chromium, or MI_SHADEEDIT_CHROMIUM)")
        return
    from .bench_editor import kernel_step
    from .scenes import SPHERE_XML

    size, drags, steps = 384, max(3, min(cfg.repeats, 6)), 60
    kernel = kernel_step(size, cfg.repeats)["steps"]  # the kernel-side row, this same run
    t_kernel = _median(kernel)
    cases = [("app", "standalone app", False, ""), ("app", "standalone app", True, ""),
             ("lab", "JupyterLab, direct link", False, ""),
             ("lab", "JupyterLab, direct link", True, ""),
             ("lab", "JupyterLab, comm only (a remote kernel)", False,
              "import os; os.environ['MI_SHADEEDIT_LINK'] = '0'")]
    for front, label, busy, prelude in cases:
        load = os.getloadavg()[0]
        m = measure(front, SPHERE_XML, size=size, drags=drags, steps=steps, prelude=prelude,
                    busy=busy)
        f = figures(m)
        w, h = m["frame_sizes"][0] if m["frame_sizes"] else (0, 0)
        met = (f["median_ms"] <= TARGET_MS and f["p90_ms"] <= TARGET_P90_MS
               and f["fps"] >= 30 and f["first_frame_ms"] <= TARGET_FIRST_MS
               and f["session_first_frame_ms"] <= TARGET_SESSION_FIRST_MS)
        yield Row(
            NAME,
            f"{label}{', one core busy' if busy else ''}: move -> painted, {size}x{size}"
            f" ({w}x{h} frames)",
            "ms",
            f["median_ms"],
            m["per_move_ms"],
            baseline="kernel side (editor row: move + frame)",
            baseline_value=t_kernel,
            baseline_runs=kernel,
            ratio=f["median_ms"] / t_kernel,
            ratio_label="x the kernel side",
            target=f"median <= {TARGET_MS:.0f}, p90 <= {TARGET_P90_MS:.0f}, >= 30 fps, "
                   f"first frame <= {TARGET_FIRST_MS:.0f}, session's first <= "
                   f"{TARGET_SESSION_FIRST_MS:.0f} ms",
            met=met,
            info={
                "measured": f"headless Chromium on this machine; {drags} drags of {steps}"
                            f" moves at {MOVE_HZ:.0f} Hz (Playwright), the first the"
                            " session's; each move: its timeStamp -> the animation frame"
                            " after the first frame showing it or a later move",
                **{k: round(v, 1) for k, v in f.items()},
                "frames_during_drag": m["frames_during_drag"],
                "moves": m["moves"],
                "unanswered_moves": m["unanswered"],
                "formats": m["formats"],
                "breakdown_median_ms": breakdown(m),
                "load_average_1min_before": load,
                "page_errors": m["page_errors"],
            },
        )


if __name__ == "__main__":  # python -m benchmarks.bench_browser [app|lab] [busy]
    from .scenes import SPHERE_XML

    front = sys.argv[1] if len(sys.argv) > 1 else "app"
    result = measure(front, SPHERE_XML, busy="busy" in sys.argv[2:])
    print(summary(result))
    print({k: round(v, 1) for k, v in figures(result).items()})
    print({k: round(v, 1) for k, v in breakdown(result).items()})
