"""Editor in a real browser: pointer move -> new pixels in the page (JupyterLab, Chromium).

The kernel-side benchmark (``bench_editor``) times a move and its frame inside Python; what a
user waits for also includes the browser's input pipeline, the websocket to the kernel and back,
the frame pacing of jupyter_rfb and the page decoding and painting the image. This module
drives the real thing: a JupyterLab server on localhost, headless Chromium (Playwright), the
editor widget in a notebook, and a mouse drag paced like a user's hand (60 moves a second).

How latency is measured, on the page's own clock (``performance.now()``):

- the page records every ``pointermove`` on the widget's image: its ``timeStamp`` (when the
  input reached the page) and its position;
- the kernel records, for every frame it sends, the position of the newest pointer event the
  frame shows (a wrapper around ``handle_event`` / ``get_frame`` / ``send`` installed in the
  notebook: this works for any version of the editor, so that before and after compare alike);
- the page records, for every frame it shows, the animation frame after the image's ``load``
  (the frame in which the new image is painted) and which frame it was.

The latency of a move is the time from its ``timeStamp`` to the first shown frame that shows it
or a later move. Every move counts, also those coalesced into a later frame.

The same harness drives ``tests/test_browser.py``. Needs Chromium (``apt-get install chromium``,
or ``MI_SHADEEDIT_CHROMIUM``), JupyterLab and Playwright (the test extra).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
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
#: Target of issue 7: a move shows up within two frames of a 60 Hz screen (>= 30 fps).
TARGET_MS = 33.0
#: Pointer moves per second while dragging (a user's hand on a 60 Hz screen).
MOVE_HZ = 60.0

#: Installed in the page before anything else runs (Playwright's add_init_script).
PAGE_LOG_JS = r"""
(() => {
  const log = window.__shadeeditLog = {
    moves: [], srcs: [], shown: [], errors: [], timeOrigin: performance.timeOrigin }
  const isView = (el) => el && el.classList && el.classList.contains('renderview-view')
  window.addEventListener('pointermove', (ev) => {
    if (isView(ev.target)) {
      log.moves.push([ev.timeStamp, performance.now(), ev.offsetX, ev.offsetY, ev.buttons])
    }
  }, true)
  // A frame is shown when the view's image loads a new source, or (the editor's direct
  // link) when the editor puts one on its canvas over the image ('shadeedit-frame').
  const shown = (img, src, w, h) => {
    const t = performance.now()
    const d = img.dataset
    const frame = d.shadeeditFrame
    requestAnimationFrame(() => log.shown.push(
      [t, performance.now(), src, frame === undefined ? null : Number(frame), w, h,
       { arrived: Number(d.shadeeditArrived), swapped: Number(d.shadeeditSwapped),
         moveTime: Number(d.shadeeditMoveTime) * 1e3 }]))
  }
  document.addEventListener('load', (ev) => {
    const img = ev.target
    if (!isView(img) || !(img.naturalWidth > 1)) { return }
    shown(img, img.currentSrc || img.src, img.naturalWidth, img.naturalHeight)
  }, true)
  document.addEventListener('shadeedit-frame', (ev) => {
    const img = ev.target
    const canvas = img.parentElement && img.parentElement.querySelector('canvas.shadeedit-frame')
    if (!isView(img) || !canvas) { return }
    shown(img, 'canvas', canvas.width, canvas.height)
  }, true)
  new MutationObserver((mutations) => {
    for (const m of mutations) {
      const src = m.target.getAttribute('src') || ''
      if (isView(m.target) && src.startsWith('blob:')) { log.srcs.push([performance.now(), src]) }
    }
  }).observe(document, { subtree: true, attributes: true, attributeFilter: ['src'] })
  window.addEventListener('error', (ev) => log.errors.push(String(ev.message)))
})()
"""

#: Appended to the notebook cell that makes ``editor``: the kernel's log of the frames it sends.
KERNEL_LOG_PY = r"""
import time as _time
_bench = {"xy": None, "frame_xy": None, "frames": [], "ms": None, "recv": None}
def _bench_wrap(editor, bench=_bench):
    handle, get_frame, send = editor.handle_event, editor.get_frame, editor.send
    def handle_event(event):
        if event.get("event_type", event.get("type")) in ("pointer_down", "pointer_move",
                                                           "pointer_up"):
            bench["xy"] = (event["x"], event["y"])
            bench["recv"] = (_time.time(), event.get("timestamp"))
        return handle(event)
    def frame():
        bench["frame_xy"], bench["frame_recv"] = bench["xy"], bench["recv"]
        t0 = _time.perf_counter()
        bench["start"] = _time.time()
        c0 = _time.process_time()
        array = get_frame()
        bench["ms"] = (_time.perf_counter() - t0) * 1e3
        bench["cpu_ms"] = (_time.process_time() - c0) * 1e3
        return array
    def send_frame(content, buffers=None):
        if isinstance(content, dict) and content.get("type") == "framebufferdata":
            bench["frames"].append({"index": content["index"], "xy": bench["frame_xy"],
                                    "mimetype": content["mimetype"], "get_frame_ms": bench["ms"],
                                    "get_frame_cpu_ms": bench.get("cpu_ms"),
                                    "sent": _time.time(), "start": bench.get("start"),
                                    "recv": bench.get("frame_recv"),
                                    "spp": getattr(editor, "frame_spp", None)})
            bench["ms"] = None
        return send(content, buffers)
    editor.handle_event, editor.get_frame, editor.send = handle_event, frame, send_frame
_bench_wrap(editor)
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


def editor_cells(scene: Path, size: int, log_out: Path, prelude: str = "",
                 factory: str = "se.Editor", **editor_kw) -> list[str]:
    """Cell 0 makes and shows ``editor`` (with the kernel's frame log); cell 1 writes the log.

    ``prelude`` runs first; ``factory`` is the expression of the editor's class (another
    version of it, to compare)."""
    args = "".join(f", {k}={v!r}" for k, v in editor_kw.items())
    return [
        f"import mi_shadeedit as se\n{prelude}\n"
        f"editor = {factory}({str(scene)!r}, size=({size}, {size}){args})\n"
        f"{KERNEL_LOG_PY}\n"
        f"editor",
        f"import json as _json\n"
        f"with open({str(log_out)!r} + '.part', 'w') as _f:\n"
        f"    _json.dump(_bench['frames'], _f)\n"
        f"import os as _os\n"
        f"_os.replace({str(log_out)!r} + '.part', {str(log_out)!r})",
    ]


def run_cell(page, index: int) -> None:
    """Run the notebook's cell ``index`` as a user does (click into it, Shift+Enter)."""
    page.locator(".jp-Notebook .jp-Cell").nth(index).locator(".cm-content").click()
    page.keyboard.press("Shift+Enter")


def open_notebook(page, url: str, name: str, timeout_ms: int = 120_000):
    """Open notebook ``name``, wait for the kernel, run cell 0 and return the widget's image
    element once it shows a frame."""
    # reset: a fresh workspace, so no notebook of an earlier run is restored beside it.
    page.goto(f"{url}/lab/tree/{name}?token={TOKEN}&reset")
    page.locator(".jp-Notebook .jp-Cell").first.wait_for(timeout=timeout_ms)
    # The kernel is up when the status bar says so (JupyterLab 4: "... | Idle").
    page.wait_for_function("document.body.innerText.includes('| Idle')", timeout=timeout_ms)
    run_cell(page, 0)
    view = page.wait_for_selector("img.renderview-view", timeout=timeout_ms)
    page.wait_for_function("window.__shadeeditLog.shown.length > 0", timeout=timeout_ms)
    view.scroll_into_view_if_needed()
    return view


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


def analyse(log: dict, frames: list[dict], t0: float, t1: float) -> dict:
    """Latency of every pointer move with the left button down in page time [t0, t1].

    ``log`` is the page's log, ``frames`` the kernel's (see the module notes). Returns the
    per-move latencies (ms), the per-frame latencies (newest move a frame shows -> painted),
    the frames the page showed in the window, and per frame the hops of its latency
    (:data:`HOPS`; the kernel's clock is put on the page's with ``performance.timeOrigin``,
    both are this machine's): the move's input -> the page's handler (jupyter_rfb's event
    timestamp) -> the kernel's handle_event -> get_frame starts -> ends -> the frame is sent
    (encoded) -> it reaches the page -> decoded, in the view -> painted.
    """
    moves = [m for m in log["moves"] if t0 <= m[0] <= t1 and m[4] & 1]
    blob_index = {src: i + 1 for i, (_, src) in enumerate(log["srcs"])}
    kernel = {f["index"]: f for f in frames}

    def move_of(xy) -> int:
        """Index (into ``moves``) of the newest move at position ``xy``; -1 if none."""
        if xy is None:
            return -1
        for j in range(len(moves) - 1, -1, -1):
            if abs(moves[j][2] - xy[0]) < 1e-3 and abs(moves[j][3] - xy[1]) < 1e-3:
                return j
        return -1

    origin = log.get("timeOrigin", 0.0)

    def page_ms(epoch_s):  # the kernel's clock (time.time()) on the page's
        return None if epoch_s is None else epoch_s * 1e3 - origin

    shown, hops = [], []
    for t_load, t_paint, src, frame, w, h, *extra in log["shown"]:
        index = frame if frame is not None else blob_index.get(src)
        f = kernel.get(index)
        if f is None or t_paint < t0:
            continue
        move = move_of(f["xy"])
        shown.append({"t_load": t_load, "t_paint": t_paint, "index": index,
                      "move": move, "size": (w, h), "mimetype": f["mimetype"],
                      "spp": f.get("spp"), "get_frame_ms": f.get("get_frame_ms")})
        page = extra[0] if extra else {}
        recv = f.get("recv")
        if (move >= 0 and recv and recv[1] is not None and f.get("start")
                and f.get("get_frame_ms") is not None and t_paint <= t1):
            t = [moves[move][0], recv[1] * 1e3, page_ms(recv[0]), page_ms(f["start"]),
                 page_ms(f["start"]) + f["get_frame_ms"], page_ms(f["sent"]),
                 page.get("arrived"), page.get("swapped"), t_paint]
            if all(isinstance(v, (int, float)) and math.isfinite(v) for v in t):
                hops.append([b - a for a, b in zip(t, t[1:], strict=False)])
    per_move, unanswered = [], 0
    for i, m in enumerate(moves):
        t = [s["t_paint"] for s in shown if s["move"] >= i and s["t_paint"] >= m[0]]
        if t:
            per_move.append(min(t) - m[0])
        else:
            unanswered += 1
    during = [s for s in shown if s["t_paint"] <= t1 + 1e-9 and s["move"] >= 0]
    per_frame = [s["t_paint"] - moves[s["move"]][0] for s in during]
    dispatch = [m[1] - m[0] for m in moves]
    return {
        "moves": len(moves),
        "unanswered": unanswered,
        "per_move_ms": per_move,
        "per_frame_ms": per_frame,
        "frames_during_drag": len({s["index"] for s in during}),
        "distinct_positions_shown": len({s["move"] for s in during}),
        "frame_sizes": sorted({tuple(s["size"]) for s in during}),
        "drag_seconds": (t1 - t0) / 1e3,
        "get_frame_ms": [s["get_frame_ms"] for s in during if s["get_frame_ms"] is not None],
        "dispatch_ms": dispatch,
        "hops_ms": hops,
    }


def launch(playwright):
    path = chromium()
    if not path:
        raise RuntimeError("the browser benchmark needs Chromium: apt-get install chromium"
                           " (or set MI_SHADEEDIT_CHROMIUM)")
    return playwright.chromium.launch(executable_path=path, headless=True, args=CHROMIUM_FLAGS)


def measure(scene: Path, size: int = 384, drags: int = 3, steps: int = 90,
            editor_kw: dict | None = None, workdir: Path | None = None, prelude: str = "",
            factory: str = "se.Editor") -> dict:
    """Open the editor in JupyterLab + Chromium and make ``drags`` drags of ``steps`` moves
    each at :data:`MOVE_HZ`; returns :func:`analyse`'s figures over all of them."""
    from playwright.sync_api import sync_playwright

    with contextlib.ExitStack() as stack:
        root = Path(workdir or stack.enter_context(tempfile.TemporaryDirectory()))
        log_out = root / "frames.json"
        write_notebook(root / "bench.ipynb", editor_cells(
            scene, size, log_out, prelude=prelude, factory=factory, **(editor_kw or {})))
        url = stack.enter_context(jupyter_lab(root))
        p = stack.enter_context(sync_playwright())
        browser = launch(p)
        stack.callback(browser.close)
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.add_init_script(PAGE_LOG_JS)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        view = open_notebook(page, url, "bench.ipynb")
        time.sleep(2.0)  # the first frames, compilation, the lossless frame
        view.scroll_into_view_if_needed()
        box = view.bounding_box()
        if box["y"] < 0 or box["y"] + box["height"] > page.viewport_size["height"]:
            raise RuntimeError(f"the widget is not inside the page's viewport: {box}")
        windows = []
        for _ in range(drags):
            grab = (0.36 * size, 0.36 * size)  # on the highlight of scenes/sphere.xml
            drop = (0.52 * size, 0.47 * size)
            path = drag_path(grab, drop, steps, loops=1.0, radius=0.06 * size)
            page.mouse.move(box["x"] + grab[0], box["y"] + grab[1])
            page.mouse.down()
            time.sleep(0.3)
            t0 = page.evaluate("performance.now()")
            paced_moves(page, [(box["x"] + x, box["y"] + y) for x, y in path])
            t1 = page.evaluate("performance.now()")
            time.sleep(0.3)
            page.mouse.up()
            time.sleep(1.0)
            windows.append((t0, t1))
            page.keyboard.press("Control+z")  # every drag starts from the same scene
            time.sleep(0.5)
        run_cell(page, 1)
        wait_for_file(log_out)
        log = page_log(page)
        frames = json.loads(log_out.read_text())
    parts = [analyse(log, frames, t0, t1) for t0, t1 in windows]
    out = {k: sum((p[k] for p in parts), []) for k in
           ("per_move_ms", "per_frame_ms", "get_frame_ms", "dispatch_ms", "hops_ms")}
    out.update({k: sum(p[k] for p in parts) for k in
                ("moves", "unanswered", "frames_during_drag", "distinct_positions_shown",
                 "drag_seconds")})
    out["frame_sizes"] = sorted({s for p in parts for s in p["frame_sizes"]})
    out["page_errors"] = errors + log["errors"]
    return out


def _median(xs) -> float:
    return statistics.median(xs) if xs else float("nan")


#: The hops of a frame's latency (see :func:`analyse`).
HOPS = ("input -> page handler", "page -> kernel", "kernel queue", "get_frame",
        "encode", "kernel -> page", "decode", "swap -> painted")


def breakdown(m: dict) -> dict:
    """Median of each hop of the frames shown while dragging (ms)."""
    rows = m.get("hops_ms") or []
    return {h: _median([r[i] for r in rows]) for i, h in enumerate(HOPS)} if rows else {}


def summary(m: dict) -> str:
    fps = m["frames_during_drag"] / max(m["drag_seconds"], 1e-9)
    return (f"per move {_median(m['per_move_ms']):.1f} ms, per frame "
            f"{_median(m['per_frame_ms']):.1f} ms, {m['frames_during_drag']} frames in "
            f"{m['drag_seconds']:.2f} s ({fps:.1f} fps), "
            f"{m['moves']} moves ({m['unanswered']} unanswered), get_frame "
            f"{_median(m['get_frame_ms']):.1f} ms, sizes {m['frame_sizes']}")


@benchmark(NAME, order=36)
def run(cfg: Config) -> Iterator[Row]:
    """pointer move -> new pixels in the page (JupyterLab + Chromium); baseline: the kernel."""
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

    size, drags, steps = 384, max(2, min(cfg.repeats, 5)), 90
    load = os.getloadavg()[0]
    m = measure(SPHERE_XML, size=size, drags=drags, steps=steps)
    # The same over jupyter_rfb's comm alone (what a page gets that cannot reach the kernel's
    # direct link: a remote server), for the record beside it.
    comm = measure(SPHERE_XML, size=size, drags=drags, steps=steps,
                   prelude="import os; os.environ['MI_SHADEEDIT_LINK'] = '0'")
    kernel = kernel_step(size, cfg.repeats)["steps"]  # the kernel-side row, this same run
    t, t_kernel = _median(m["per_move_ms"]), _median(kernel)
    fps = m["frames_during_drag"] / max(m["drag_seconds"], 1e-9)
    w, h = m["frame_sizes"][0] if m["frame_sizes"] else (0, 0)
    yield Row(
        NAME,
        f"pointer move -> pixels in the page, {size}x{size} widget ({w}x{h} frames, 1 spp)",
        "ms",
        t,
        m["per_move_ms"],
        baseline="kernel side (editor row: move + frame + JPEG)",
        baseline_value=t_kernel,
        baseline_runs=kernel,
        ratio=t / t_kernel,
        ratio_label="x the kernel side",
        target=f"<= {TARGET_MS:.0f} ms median (>= 30 fps)",
        met=t <= TARGET_MS,
        info={
            "measured": "JupyterLab + headless Chromium on this machine; "
                        f"{drags} drags of {steps} moves at {MOVE_HZ:.0f} Hz (Playwright); "
                        "each move: its pointermove timeStamp -> the animation frame after "
                        "the load of the first frame showing it or a later move",
            "per_frame_median_ms": _median(m["per_frame_ms"]),
            "frames_per_second": fps,
            "frames_during_drag": m["frames_during_drag"],
            "moves": m["moves"],
            "unanswered_moves": m["unanswered"],
            "breakdown_median_ms": breakdown(m),
            "get_frame_median_ms": _median(m["get_frame_ms"]),
            "load_average_1min_before": load,
            "page_errors": m["page_errors"],
            "comm_only": {"per_move_median_ms": _median(comm["per_move_ms"]),
                          "per_frame_median_ms": _median(comm["per_frame_ms"]),
                          "frames_per_second": comm["frames_during_drag"]
                          / max(comm["drag_seconds"], 1e-9),
                          "breakdown_median_ms": breakdown(comm)},
        },
    )


if __name__ == "__main__":  # python -m benchmarks.bench_browser [size]: one measurement
    from .scenes import SPHERE_XML

    result = measure(SPHERE_XML, size=int(sys.argv[1]) if len(sys.argv) > 1 else 384)
    print(summary(result))
    print({k: round(v, 1) for k, v in breakdown(result).items()})
