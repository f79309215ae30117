"""The editor in a real browser: JupyterLab in headless Chromium, a mouse drag via Playwright.

The drag goes through everything a user's does: Chromium's pointer events, jupyter_rfb's front
end, the kernel's websocket, Editor.handle_event, the renders, the JPEG/PNG frames back. The
test then checks what the user would: the highlight went where the mouse went, and the saved
edit is the drag a Session makes between the same two points.

Needs Chromium (`apt-get install chromium`; `.ci/run` installs it) and the test extra
(playwright, jupyterlab). ``MI_SHADEEDIT_CHROMIUM`` overrides the browser's path.
"""

import json
import os
import shutil
import socket
import subprocess
import sys
import time

import mitsuba as mi
import numpy as np
import pytest
from conftest import SPHERE_XML

import mi_shadeedit as se

SIZE = 320
GRAB, DROP = (105, 105), (165, 150)  # widget pixels: the highlight, and down-right of it
TOKEN = "shadeedit-test"
CHROMIUM_FLAGS = [  # the closed network refuses Chromium's background connections
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]


def _chromium() -> str:
    path = os.environ.get("MI_SHADEEDIT_CHROMIUM") or shutil.which("chromium")
    if not path:
        pytest.fail("the browser test needs Chromium: apt-get install chromium"
                    " (or set MI_SHADEEDIT_CHROMIUM)")
    return path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _notebook(path, edits_out):
    cells = [
        f"import mi_shadeedit as se\n"
        f"editor = se.Editor({str(SPHERE_XML)!r}, size=({SIZE}, {SIZE}), spp=4)\n"
        f"editor",
        f"editor.session.save_edits({str(edits_out)!r})",
    ]
    path.write_text(json.dumps({
        "cells": [{"cell_type": "code", "execution_count": None, "id": f"c{i}", "metadata": {},
                   "outputs": [], "source": src} for i, src in enumerate(cells)],
        "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python",
                                    "name": "python3"}},
        "nbformat": 4, "nbformat_minor": 5,
    }))


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server on localhost with its own, empty configuration."""
    root = tmp_path_factory.mktemp("lab")
    env = {**os.environ, **{k: str(root / d) for k, d in [
        ("JUPYTER_CONFIG_DIR", "cfg"), ("JUPYTER_DATA_DIR", "data"),
        ("JUPYTER_RUNTIME_DIR", "run"), ("JUPYTERLAB_SETTINGS_DIR", "settings"),
        ("JUPYTERLAB_WORKSPACES_DIR", "workspaces")]}}
    port = _free_port()
    log = open(root / "server.log", "w")
    server = subprocess.Popen(
        [sys.executable, "-m", "jupyter", "lab", "--no-browser", "--allow-root",
         "--ip=127.0.0.1", f"--port={port}", f"--ServerApp.token={TOKEN}",
         f"--ServerApp.root_dir={root}", "--LabApp.news_url="],
        env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), 0.2).close()
                break
            except OSError:
                if server.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(f"JupyterLab did not start:\n{(root / 'server.log').read_text()}")
                time.sleep(0.1)
        yield f"http://127.0.0.1:{port}", root
    finally:
        server.terminate()
        server.wait(30)
        log.close()


def _widget_image(element, path) -> np.ndarray:
    """The widget as the page shows it: sRGB values in [0, 1], SIZE x SIZE."""
    element.screenshot(path=str(path))
    image = np.array(mi.Bitmap(str(path)).convert(mi.Bitmap.PixelFormat.RGB,
                                                  mi.Struct.Type.Float32, srgb_gamma=True))
    return image[:SIZE, :SIZE]


def _highlight_centre(image, margin=8) -> np.ndarray:
    """Centroid (x, y) of the brightest pixels, away from the page's rounded white corners."""
    grey = image[margin:-margin, margin:-margin].mean(-1)
    ys, xs = np.nonzero(grey >= 0.97 * grey.max())
    return np.array([xs.mean(), ys.mean()]) + margin


def _wait_for_stable_frame(element, tmp_path, previous=None, timeout=60.0) -> np.ndarray:
    """The widget's image once it shows a frame (the editor's dark background in the
    left margin, not the page's white), differs from ``previous`` and stays the same for 1 s."""
    deadline = time.monotonic() + timeout
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        image = _widget_image(element, tmp_path / "frame.png")
        if image[SIZE // 2, 6].max() > 0.5:  # no frame yet (the corners are rounded)
            last = None
        elif last is None or not np.array_equal(image, last):
            last, since = image, time.monotonic()
        elif time.monotonic() - since > 1.0 and (previous is None
                                                 or not np.array_equal(image, previous)):
            return image
        time.sleep(0.2)
    shutil.copy(tmp_path / "frame.png", tmp_path / "unsettled.png")
    pytest.fail(f"the widget's frame did not settle (see {tmp_path / 'unsettled.png'})")


def test_a_mouse_drag_in_jupyterlab_moves_the_highlight(lab, tmp_path):
    from playwright.sync_api import sync_playwright

    url, root = lab
    edits_out = root / "edits.json"
    _notebook(root / "editor.ipynb", edits_out)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=_chromium(), headless=True,
                                    args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.goto(f"{url}/lab/tree/editor.ipynb?token={TOKEN}")
            cells = page.locator(".jp-Notebook .jp-Cell")
            cells.first.wait_for(timeout=90_000)
            # The kernel is up when the status bar says so (JupyterLab 4: "... | Idle").
            page.wait_for_function("document.body.innerText.includes('| Idle')",
                                   timeout=90_000)
            cells.nth(0).locator(".cm-content").click()
            page.keyboard.press("Shift+Enter")
            try:
                view = page.wait_for_selector("img.renderview-view", timeout=120_000)
            except Exception:
                page.screenshot(path=str(tmp_path / "page.png"))
                raise
            before = _wait_for_stable_frame(view, tmp_path)
            box = view.bounding_box()
            assert (round(box["width"]), round(box["height"])) == (SIZE, SIZE)

            page.mouse.move(box["x"] + GRAB[0], box["y"] + GRAB[1])
            page.mouse.down()
            page.mouse.move(box["x"] + DROP[0], box["y"] + DROP[1], steps=12)
            page.mouse.up()
            after = _wait_for_stable_frame(view, tmp_path, previous=before)

            cells.nth(1).locator(".cm-content").click()
            page.keyboard.press("Shift+Enter")
            deadline = time.monotonic() + 60
            while not edits_out.exists() and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            browser.close()

    # The page shows the editor's frame: to 8-bit rounding, except along the silhouette (the
    # page places the image at a fractional position; and it rounds the widget's corners).
    twin = se.Session(SPHERE_XML, width=SIZE, height=SIZE)
    want_before = _srgb(_twin_frame(twin))
    diff = np.abs(before - want_before)[8:-8, 8:-8]
    assert np.percentile(diff, 95) <= 2.5 / 255 and diff.mean() < 0.01
    assert np.linalg.norm(_highlight_centre(before) - _highlight_centre(want_before)) < 1.5
    # What was recorded: one drag, between the surface points under the two mouse positions.
    drags = se.load_edits(edits_out).drags
    assert len(drags) == 1
    grab = twin.pick(GRAB[0] - 0.5, GRAB[1] - 0.5)
    drop = twin.pick(DROP[0] - 0.5, DROP[1] - 0.5, nearest=True)
    pixel = 2 * np.tan(np.radians(15)) * 3.5 / SIZE  # one pixel on the sphere's front
    assert np.linalg.norm(np.subtract(drags[0].source, grab)) < 1.5 * pixel
    assert np.linalg.norm(np.subtract(drags[0].target, drop)) < 1.5 * pixel
    # What the user sees: the highlight went with the mouse, as far as the API's drag takes it.
    twin.drag(drags[0].source, drags[0].target, radius=drags[0].radius)
    want_after = _highlight_centre(_srgb(_twin_frame(twin)))
    moved = _highlight_centre(after) - _highlight_centre(before)
    assert np.linalg.norm(_highlight_centre(after) - want_after) < 2
    assert np.linalg.norm(moved) > 30 and moved @ np.subtract(DROP, GRAB) > 0


def _twin_frame(session):
    from mi_shadeedit.widget import BACKGROUND

    cam = session.camera((SIZE, SIZE), alpha=True)
    return session.render(spp=4, sensor=cam, background=BACKGROUND)


def _srgb(image):
    return np.asarray(mi.util.convert_to_bitmap(image)).astype(np.float32) / 255
