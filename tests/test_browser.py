"""The editor in a real browser: JupyterLab in headless Chromium, a mouse drag via Playwright.

The drag goes through everything a user's does: Chromium's pointer events, jupyter_rfb's front
end (with the editor's additions), the kernel's websocket, Editor.handle_event, the renders, the
JPEG/PNG frames back. The test then checks what the user would: the drag shows many frames
at the widget's own resolution (not one at the end), a crisp frame comes while the button is
still down once the pointer rests, the highlight went where the mouse went, the saved edit is
the drag a Session makes between the same two points, and R (back to the scene's camera) works
without a front-end error. It also measures the latency in the page (printed, not judged:
``python -m benchmarks --only browser`` records it).

Needs Chromium (`apt-get install chromium`; `.ci/run` installs it) and the test extra
(playwright, jupyterlab). ``MI_SHADEEDIT_CHROMIUM`` overrides the browser's path.
"""

import json
import shutil
import sys
import time

import mitsuba as mi
import numpy as np
import pytest
from conftest import ROOT, SPHERE_XML

import mi_shadeedit as se

if str(ROOT) not in sys.path:  # the harness is shared with the benchmark
    sys.path.insert(0, str(ROOT))
from benchmarks import bench_browser as harness  # noqa: E402

SIZE = 320
SPP = 4
GRAB, DROP = (105, 105), (165, 150)  # widget pixels: the highlight, and down-right of it
MOVES = 90  # 1.5 s of dragging at 60 moves a second


def _chromium() -> str:
    path = harness.chromium()
    if not path:
        pytest.fail("the browser test needs Chromium: apt-get install chromium"
                    " (or set MI_SHADEEDIT_CHROMIUM)")
    return path


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server on localhost with its own, empty configuration."""
    root = tmp_path_factory.mktemp("lab")
    try:
        with harness.jupyter_lab(root) as url:
            yield url, root
    except RuntimeError as e:
        pytest.fail(str(e))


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


def _shown(page) -> dict:
    """What the widget's image shows now: frame index and samples per pixel."""
    return page.evaluate("""() => {
        const d = document.querySelector('img.renderview-view').dataset
        return { frame: Number(d.shadeeditFrame), spp: Number(d.shadeeditSpp) }
    }""")


#: How frames and events travel: the editor's direct WebSocket (the page and the kernel on one
#: machine, as here), or jupyter_rfb's comm alone (a remote server; MI_SHADEEDIT_LINK=0).
#: One line each: the cell keeps its height, and the page lays the widget out where the
#: comparisons below expect it (a screenshot of an image at a fractional row has a row more).
CHANNELS = {"link": "import os; os.environ['MI_SHADEEDIT_LINK'] = '1'",
            "comm": "import os; os.environ['MI_SHADEEDIT_LINK'] = '0'"}


@pytest.mark.parametrize("channel", list(CHANNELS))
def test_a_mouse_drag_in_jupyterlab_moves_the_highlight(lab, tmp_path, channel):
    from playwright.sync_api import sync_playwright

    url, root = lab
    edits_out, frames_out = root / f"edits-{channel}.json", root / f"frames-{channel}.json"
    cells = harness.editor_cells(SPHERE_XML, SIZE, frames_out, prelude=CHANNELS[channel],
                                 spp=SPP)
    cells.append(f"editor.session.save_edits({str(edits_out)!r})")
    harness.write_notebook(root / f"editor-{channel}.ipynb", cells)
    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=_chromium(), headless=True,
                                    args=harness.CHROMIUM_FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.add_init_script(harness.PAGE_LOG_JS)
            page.on("pageerror", lambda e: errors.append(str(e)))
            try:
                view = harness.open_notebook(page, url, f"editor-{channel}.ipynb")
            except Exception:
                page.screenshot(path=str(tmp_path / "page.png"))
                raise
            before = _wait_for_stable_frame(view, tmp_path)
            box = view.bounding_box()
            assert (round(box["width"]), round(box["height"])) == (SIZE, SIZE)

            # A first, short drag compiles the drag's kernels; Ctrl+Z takes it back.
            page.mouse.move(box["x"] + GRAB[0], box["y"] + GRAB[1])
            page.mouse.down()
            page.mouse.move(box["x"] + GRAB[0] + 20, box["y"] + GRAB[1] + 10, steps=5)
            page.mouse.up()
            _wait_for_stable_frame(view, tmp_path, previous=before)
            page.keyboard.press("Control+z")
            undone = _wait_for_stable_frame(view, tmp_path)

            # A drag paced like a hand: 60 moves a second, then the pointer rests with the
            # button still down.
            page.mouse.move(box["x"] + GRAB[0], box["y"] + GRAB[1])
            page.mouse.down()
            time.sleep(0.3)
            t0 = page.evaluate("performance.now()")
            path = harness.drag_path(GRAB, DROP, MOVES)
            harness.paced_moves(page, [(box["x"] + x, box["y"] + y) for x, y in path])
            t1 = page.evaluate("performance.now()")
            deadline = time.monotonic() + 30
            while _shown(page)["spp"] < SPP and time.monotonic() < deadline:
                time.sleep(0.02)
            rested = _shown(page)
            t_crisp = page.evaluate("performance.now()") - t1
            page.mouse.up()
            after = _wait_for_stable_frame(view, tmp_path, previous=before)

            # Orbit (right-drag), then R: back to the scene's camera, without a page error.
            page.mouse.move(box["x"] + 200, box["y"] + 160)
            page.mouse.down(button="right")
            page.mouse.move(box["x"] + 150, box["y"] + 170, steps=8)
            page.mouse.up(button="right")
            orbited = _wait_for_stable_frame(view, tmp_path, previous=after)
            page.keyboard.press("r")
            reset = _wait_for_stable_frame(view, tmp_path, previous=orbited)

            harness.run_cell(page, 1)
            harness.wait_for_file(frames_out)
            harness.run_cell(page, 2)
            harness.wait_for_file(edits_out)
            log = harness.page_log(page)
        finally:
            browser.close()

    # Dragging shows the drag live: frames of intermediate positions before the release, at
    # the widget's own resolution (how many a second is speed: benchmarks/bench_browser.py).
    drag = harness.analyse(log, json.loads(frames_out.read_text()), t0, t1)
    print(f"\nin the page, {harness.summary(drag)}; the finished frame {t_crisp:.0f} ms"
          f" after the last move\n{harness.breakdown(drag)}")
    assert drag["moves"] >= MOVES // 2 and drag["unanswered"] == 0
    assert drag["frames_during_drag"] >= 2 and drag["distinct_positions_shown"] >= 2
    assert drag["frame_sizes"] == [(SIZE - 2, SIZE - 2)]  # the image inside its 1 px border
    # Over the link the frames are put on the editor's canvas; over the comm, image sources.
    during = {shown[2] == "canvas" for shown in log["shown"] if t0 <= shown[1] <= t1}
    assert during == {channel == "link"}
    # The pointer rested with the button down: the page showed the finished frame then.
    assert rested["spp"] == SPP
    assert not errors and not log["errors"], errors + log["errors"]
    diff = np.abs(undone - before)[8:-8, 8:-8]  # Ctrl+Z: the frame before the first drag
    assert np.percentile(diff, 95) <= 2.5 / 255 and diff.mean() < 0.01
    diff = np.abs(reset - after)[8:-8, 8:-8]  # R: the same view as before the orbit
    assert np.abs(orbited - after).mean() > 0.01
    assert np.percentile(diff, 95) <= 2.5 / 255 and diff.mean() < 0.01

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
    drop = twin.pick(DROP[0] - 0.5, DROP[1] - 0.5, nearest=True, shape=grab.shape).point
    grab = grab.point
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
    return session.render(spp=SPP, sensor=cam, background=BACKGROUND)


def _srgb(image):
    return np.asarray(mi.util.convert_to_bitmap(image)).astype(np.float32) / 255
