"""The editor in a real browser: headless Chromium driven by Playwright, both front ends.

- The standalone app (``shadeedit edit``, a process of its own): a mouse drag moves the
  highlight where the mouse went (every move shown; frames follow the pointer), Ctrl+Z
  takes it back, the page saves an edit file and loads it back, renders to a file, the page
  reloads and a drag works again.
- The Jupyter widget in JupyterLab, with the same front-end files, over the direct link and
  over the comm alone: the drag shows live, the finished frame is the Session's render, R
  works, and after the page reloads the widget shows frames again and takes drags.

Behaviour only: how fast is measured by ``python -m benchmarks --only browser`` (the same
harness, benchmarks/bench_browser.py). Needs Chromium (`apt-get install chromium`;
`.ci/run` installs it) and the test extra (playwright, jupyterlab).
"""

import base64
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
GRAB, DROP = (105, 105), (165, 150)  # view pixels: the highlight, and down-right of it
MOVES = 60  # one second of dragging at 60 moves a second


def _chromium() -> str:
    path = harness.chromium()
    if not path:
        pytest.fail("the browser test needs Chromium: apt-get install chromium"
                    " (or set MI_SHADEEDIT_CHROMIUM)")
    return path


def _canvas_image(page, path) -> np.ndarray:
    """The pixels painted on the editor's canvas (read back from it, so that where the page
    lays the canvas out, at a fractional position or not, does not blend them): sRGB values
    in [0, 1], SIZE x SIZE; also written to ``path`` (PNG) for a look."""
    data = page.evaluate(f"document.querySelector('{harness.CANVAS}').toDataURL('image/png')")
    path.write_bytes(base64.b64decode(data.split(",", 1)[1]))
    image = np.array(mi.Bitmap(str(path)).convert(mi.Bitmap.PixelFormat.RGB,
                                                  mi.Struct.Type.Float32, srgb_gamma=True))
    return image[:SIZE, :SIZE]


def _highlight_centre(image, margin=8) -> np.ndarray:
    """Centroid (x, y) of the brightest pixels."""
    grey = image[margin:-margin, margin:-margin].mean(-1)
    ys, xs = np.nonzero(grey >= 0.97 * grey.max())
    return np.array([xs.mean(), ys.mean()]) + margin


def _shown(page) -> dict:
    """What the canvas shows now: frame index and samples per pixel (-1: none yet)."""
    return page.evaluate(f"""() => {{
        const c = document.querySelector('{harness.CANVAS}')
        const d = c ? c.dataset : {{}}
        return {{ frame: Number(d.shadeeditFrame ?? -1), spp: Number(d.shadeeditSpp ?? -1),
                  edits: Number(document.querySelector('.shadeedit')?.dataset.edits ?? -1),
                  message: document.querySelector('.se-message')?.textContent ?? '' }}
    }}""")


def _settle(page, tmp_path, previous=None, timeout=60.0) -> np.ndarray:
    """The canvas once it shows a finished frame (SPP samples) that differs from
    ``previous`` and stays the same for 0.5 s."""
    deadline = time.monotonic() + timeout
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        if _shown(page)["spp"] >= SPP:
            image = _canvas_image(page, tmp_path / "frame.png")
            if last is None or not np.array_equal(image, last):
                last, since = image, time.monotonic()
            elif time.monotonic() - since > 0.5 and (previous is None
                                                     or not np.array_equal(image, previous)):
                return image
        time.sleep(0.1)
    shutil.copy(tmp_path / "frame.png", tmp_path / "unsettled.png")
    pytest.fail(f"the editor's frame did not settle (see {tmp_path / 'unsettled.png'})")


def _drag(page, box, grab=GRAB, drop=DROP, moves=MOVES):
    """A one-second drag as a hand makes it; returns the page times (down, last move)."""
    return harness.drag(page, box, grab, drop, moves, rest=0.3)


#: The passes the editor refines a frame in at SPP = 4: (samples per pixel, seed).
PASSES = ((1, 0), (1, 1), (2, 2))


def _twin_frame(session):
    """What the editor's finished frame is: its passes rendered by the Session, averaged."""
    from mi_shadeedit.widget import BACKGROUND

    cam = session.camera((SIZE, SIZE), alpha=True)
    assert sum(n for n, _ in PASSES) == SPP
    return sum(n * session.render(spp=n, seed=seed, sensor=cam, background=BACKGROUND)
               for n, seed in PASSES) / SPP


def _srgb(image):
    return np.asarray(mi.util.convert_to_bitmap(image)).astype(np.float32) / 255


def _check_the_highlight_followed(before, after, edits_file, count=1):
    """The saved drag is the one a Session makes between the two mouse positions, and the
    page showed what that drag renders: the highlight went with the mouse."""
    twin = se.Session(SPHERE_XML, width=SIZE, height=SIZE)
    want_before = _srgb(_twin_frame(twin))
    # The page shows the editor's frame to 8-bit rounding (float32 sums in another order).
    diff = np.abs(before - want_before)[2:-2, 2:-2]
    assert np.percentile(diff, 99) <= 1.5 / 255 and diff.max() <= 2.5 / 255
    drags = se.load_edits(edits_file).drags
    assert len(drags) == count
    grab = twin.pick(GRAB[0] - 0.5, GRAB[1] - 0.5)
    drop = twin.pick(DROP[0] - 0.5, DROP[1] - 0.5, nearest=True, shape=grab.shape).point
    pixel = 2 * np.tan(np.radians(15)) * 3.5 / SIZE  # one pixel on the sphere's front
    assert np.linalg.norm(np.subtract(drags[0].source, grab.point)) < 1.5 * pixel
    assert np.linalg.norm(np.subtract(drags[0].target, drop)) < 1.5 * pixel
    twin.drag(drags[0].source, drags[0].target, radius=drags[0].radius)
    want_after = _srgb(_twin_frame(twin))
    diff = np.abs(after - want_after)[2:-2, 2:-2]
    assert np.percentile(diff, 99) <= 1.5 / 255 and diff.max() <= 2.5 / 255
    moved = _highlight_centre(after) - _highlight_centre(before)
    assert np.linalg.norm(_highlight_centre(after) - _highlight_centre(want_after)) < 1.5
    assert np.linalg.norm(moved) > 30 and moved @ np.subtract(DROP, GRAB) > 0


def _answered(log, t_down, t1, moves=MOVES):
    """Every move of the drag was shown: by a frame of it or of a later move (whenever it
    came: how soon is speed, benchmarks/bench_browser.py), at the view's own resolution."""
    drag = harness.analyse(log, t_down, t1)
    assert drag["moves"] >= moves // 2 and drag["unanswered"] == 0
    sizes = {tuple(s["size"]) for s in log["shown"] if s["painted"] >= t_down}
    assert sizes == {(SIZE, SIZE)}
    return drag


def _drag_in_steps(page, box, grab, steps):
    """A drag that holds the pointer at each of ``steps`` until the page shows a frame of
    that very position, then releases: the frames follow the pointer while the button is
    down, however long each takes."""
    page.mouse.move(box["x"] + grab[0], box["y"] + grab[1])
    page.mouse.down()
    for x, y in steps:
        page.mouse.move(box["x"] + x, box["y"] + y)
        page.wait_for_function("""() => {
            const log = window.__shadeeditLog
            const m = log.moves[log.moves.length - 1]
            return log.shown.some((s) => s.xy && s.xy[0] === m[2] && s.xy[1] === m[3])
        }""", timeout=120_000)
    page.mouse.up()


def _after_reload(page, tmp_path, after):
    """The reloaded page shows the editor's frame again, and a drag on it follows the
    pointer; returns the frame it settles to."""
    page.wait_for_function("window.__shadeeditLog.shown.length > 0", timeout=120_000)
    page.locator(harness.CANVAS).scroll_into_view_if_needed()
    reloaded = _settle(page, tmp_path)
    assert np.abs(reloaded - after).max() <= 1.5 / 255
    box = page.locator(harness.CANVAS).bounding_box()
    _drag_in_steps(page, box, (200, 200), [(195, 205), (190, 210), (180, 220)])
    return _settle(page, tmp_path, previous=reloaded)


def _launch(p):
    return p.chromium.launch(executable_path=_chromium(), headless=True,
                             args=harness.CHROMIUM_FLAGS)


def _new_page(browser, errors):
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    page.add_init_script(harness.PAGE_LOG_JS)
    page.on("pageerror", lambda e: errors.append(str(e)))
    return page


def test_the_standalone_app_drags_undoes_saves_loads_renders_and_survives_a_reload(tmp_path):
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    edits_file, image_file = tmp_path / "mine.json", tmp_path / "final.png"
    with harness.editor_app(SPHERE_XML, SIZE, tmp_path, spp=SPP) as url, \
            sync_playwright() as p:
        browser = _launch(p)
        try:
            page = _new_page(browser, errors)
            harness.open_app(page, url)
            before = _settle(page, tmp_path)
            box = page.locator(harness.CANVAS).bounding_box()
            assert (round(box["width"]), round(box["height"])) == (SIZE, SIZE)
            # The page's keys work from the start, before any click; Esc closes the help.
            page.keyboard.press("?")
            assert page.locator(".se-help").is_visible()
            page.keyboard.press("Escape")
            assert not page.locator(".se-help").is_visible()
            page.keyboard.press("s")
            page.wait_for_function("document.querySelector('.shadeedit').dataset.tool"
                                   " === 'scale'")
            page.get_by_role("button", name="Drag").click()
            page.wait_for_function("document.querySelector('.shadeedit').dataset.tool"
                                   " === 'drag'")

            t_down, t1 = _drag(page, box)
            after = _settle(page, tmp_path, previous=before)
            drag = _answered(harness.page_log(page), t_down, t1)
            print(f"\nthe app, {harness.summary({**drag, 'first_frame_ms': []})}")
            assert _shown(page)["edits"] == 1

            # Ctrl+Z: the frame before the drag; the Redo button brings the drag back.
            page.keyboard.press("Control+z")
            undone = _settle(page, tmp_path, previous=after)
            diff = np.abs(undone - before)
            assert np.percentile(diff, 99) <= 1.5 / 255 and _shown(page)["edits"] == 0
            page.get_by_role("button", name="Redo").click()
            redone = _settle(page, tmp_path, previous=undone)
            assert np.abs(redone - after).max() <= 1.5 / 255

            # Save the edit file, undo, load it back: the drag is there again.
            page.locator(".se-edits-path").fill(str(edits_file))
            page.get_by_role("button", name="Save edits").click()
            page.wait_for_function("document.querySelector('.se-message').textContent"
                                   ".startsWith('saved 1 edit')")
            assert edits_file.is_file()
            page.keyboard.press("Control+z")
            _settle(page, tmp_path, previous=redone)
            page.get_by_role("button", name="Load edits").click()
            loaded = _settle(page, tmp_path, previous=undone)
            assert np.abs(loaded - after).max() <= 1.5 / 255 and _shown(page)["edits"] == 1

            # A final render to a file, with its progress bar.
            page.locator(".se-render-path").fill(str(image_file))
            page.locator(".se-render-spp").fill("8")
            page.get_by_role("button", name="Render").click()
            page.wait_for_function("document.querySelector('.se-message').textContent"
                                   ".startsWith('wrote')", timeout=120_000)
            assert image_file.is_file()

            # The help overlay: "?" shows the keys (after a click on the canvas too); a click
            # on it closes it.
            page.locator(harness.CANVAS).click(position={"x": 5, "y": 5})
            page.keyboard.press("?")
            assert page.locator(".se-help").is_visible()
            assert "undo" in page.locator(".se-help").inner_text().lower()
            page.locator(".se-help").click()
            assert not page.locator(".se-help").is_visible()

            # The page reloads: frames again, and a drag works.
            page.reload()
            _after_reload(page, tmp_path, after)
            assert _shown(page)["edits"] == 2 and not _shown(page)["message"]
        finally:
            browser.close()
    assert not errors, errors
    # Stopped with Ctrl-C: the drag made after the reload was saved to the edit file on the
    # way out (nothing lost); the first is the one the mouse made first.
    _check_the_highlight_followed(before, after, edits_file, count=2)


#: How frames and events travel: the editor's direct WebSocket (the page and the kernel on one
#: machine, as here), or the widget's comm alone (a remote server; MI_SHADEEDIT_LINK=0).
CHANNELS = {"link": "import os; os.environ['MI_SHADEEDIT_LINK'] = '1'",
            "comm": "import os; os.environ['MI_SHADEEDIT_LINK'] = '0'"}


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server on localhost with its own, empty configuration."""
    root = tmp_path_factory.mktemp("lab")
    try:
        with harness.jupyter_lab(root) as url:
            yield url, root
    except RuntimeError as e:
        pytest.fail(str(e))


@pytest.mark.parametrize("channel", list(CHANNELS))
def test_a_mouse_drag_in_jupyterlab_moves_the_highlight(lab, tmp_path, channel):
    from playwright.sync_api import sync_playwright

    url, root = lab
    edits_out = root / f"edits-{channel}.json"
    cells = harness.editor_cells(SPHERE_XML, SIZE, prelude=CHANNELS[channel], spp=SPP)
    cells.append(f"editor.session.save_edits({str(edits_out)!r})")
    cells.append("print('edits', editor.session.edit_count)")
    harness.write_notebook(root / f"editor-{channel}.ipynb", cells)
    errors: list[str] = []
    with sync_playwright() as p:
        browser = _launch(p)
        try:
            page = _new_page(browser, errors)
            try:
                harness.open_notebook(page, url, f"editor-{channel}.ipynb")
            except Exception:
                page.screenshot(path=str(tmp_path / "page.png"))
                raise
            before = _settle(page, tmp_path)
            box = page.locator(harness.CANVAS).bounding_box()
            assert (round(box["width"]), round(box["height"])) == (SIZE, SIZE)

            t_down, t1 = _drag(page, box)
            after = _settle(page, tmp_path, previous=before)
            drag = _answered(harness.page_log(page), t_down, t1)
            print(f"\nJupyterLab ({channel}), {harness.summary({**drag, 'first_frame_ms': []})}")
            # Raw pixels over the link; over the comm JPEG while refining, PNG when finished.
            formats = {f["format"] for f in harness.page_log(page)["shown"]
                       if f["painted"] >= t_down}
            assert formats == ({"raw"} if channel == "link" else {"jpeg", "png"})

            # Orbit (right-drag), then R: back to the scene's camera, without a page error.
            page.mouse.move(box["x"] + 200, box["y"] + 160)
            page.mouse.down(button="right")
            page.mouse.move(box["x"] + 150, box["y"] + 170, steps=8)
            page.mouse.up(button="right")
            orbited = _settle(page, tmp_path, previous=after)
            assert np.abs(orbited - after).mean() > 0.01
            page.keyboard.press("r")
            reset = _settle(page, tmp_path, previous=orbited)
            assert np.abs(reset - after).max() <= 1.5 / 255

            harness.run_cell(page, 1)
            harness.wait_for_file(edits_out)
            # Saved (as a user does before a reload): the widget's view is in the file, its
            # state from the kernel, and no secret in it.
            notebook = root / f"editor-{channel}.ipynb"
            page.locator('[data-command="docmanager:save"]').first.click()
            deadline = time.monotonic() + 30
            while "widget-view" not in notebook.read_text() and time.monotonic() < deadline:
                time.sleep(0.2)
            assert "widget-view" in notebook.read_text()
            assert "ws://" not in notebook.read_text() and "token" not in notebook.read_text()

            # The page reloads (its socket closes, a new page comes): the widget shows frames
            # again from the same kernel, and takes a drag.
            page.reload()
            page.locator(".jp-Notebook .jp-Cell").first.wait_for(timeout=120_000)
            page.wait_for_selector(harness.CANVAS, timeout=120_000)
            _after_reload(page, tmp_path, after)
            assert _shown(page)["edits"] == 2
        finally:
            browser.close()
    assert not errors, errors
    _check_the_highlight_followed(before, after, edits_out)
