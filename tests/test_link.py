"""The editor's direct link (mi_shadeedit.link): a WebSocket client plays the page.

The client speaks what the front end's additions speak (widget.FRONT_END_ADDITIONS, part 4):
jupyter_rfb's event dicts as JSON text, frames back as changed rectangles of raw RGBA that it
puts together as the page's canvas does, an acknowledgement after each. The page's canvas must
end up exactly the editor's frame, and the gesture must be the Session API's drag.
"""

import asyncio
import contextlib
import io
import json

import drjit as dr
import numpy as np
import pytest
from conftest import SPHERE_XML

import mi_shadeedit as se
from mi_shadeedit.link import frame_message, read_frame_message
from mi_shadeedit.widget import Editor, changed_rect

SIZE = 96
ORTHO = {"distance": 60, "fov": 2.2}


def test_frame_messages_round_trip():
    header, pixels = read_frame_message(frame_message({"index": 3, "x": 1}, b"\x01\x02\x03"))
    assert header == {"index": 3, "x": 1} and pixels == b"\x01\x02\x03"


def test_changed_rect_is_the_smallest_rectangle_outside_which_nothing_changed():
    a = np.zeros((5, 7, 4), np.uint8)
    assert changed_rect(None, a) == (0, 0, 7, 5)
    assert changed_rect(np.zeros((5, 6, 4), np.uint8), a) == (0, 0, 7, 5)  # another size
    assert changed_rect(a, a.copy()) == (0, 0, 0, 0)
    b = a.copy()
    b[1, 2, 0] = 9
    b[3, 5, 3] = 1  # alpha counts too
    assert changed_rect(a, b) == (2, 1, 6, 4)


class Page:
    """What the front end does with the link: frames onto a canvas, acknowledged."""

    def __init__(self, ws):
        self.ws, self.canvas, self.frames = ws, None, []

    async def send(self, kind, **event):
        await self.ws.write_message(json.dumps({"type": kind, "timestamp": 0.0, **event}))

    async def frame(self, timeout=20.0):
        message = await asyncio.wait_for(self.ws.read_message(), timeout)
        assert isinstance(message, bytes), message
        header, pixels = read_frame_message(message)
        w, h = header["frame_width"], header["frame_height"]
        if self.canvas is None or self.canvas.shape[:2] != (h, w):
            assert (header["x"], header["y"], header["width"], header["height"]) == (0, 0, w, h)
            self.canvas = np.zeros((h, w, 4), np.uint8)
        x, y, rw, rh = header["x"], header["y"], header["width"], header["height"]
        self.canvas[y:y + rh, x:x + rw] = np.frombuffer(pixels, np.uint8).reshape(rh, rw, 4)
        self.frames.append(header)
        await self.send("shadeedit_ack", index=header["index"])
        return header

    async def settle(self, editor, timeout=30.0):
        """Frames until the editor's frame is finished (its spp) and shown."""
        while True:
            header = await self.frame(timeout)
            if header["shadeedit"]["spp"] >= editor.spp and header["index"] == \
                    editor._rfb_frame_index:
                return header


def _run(coro):
    return asyncio.run(asyncio.wait_for(coro, 120))


def test_a_drag_over_the_link_shows_the_editors_frames_and_is_the_api_drag():
    from tornado.websocket import websocket_connect

    async def main():
        with contextlib.redirect_stdout(io.StringIO()):  # jupyter_rfb displays an output area
            e = Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4, **ORTHO)
        url = e._shadeedit_link
        assert url.startswith("ws://127.0.0.1:")
        # A wrong token is refused: the socket closes without a frame.
        wrong = await websocket_connect(url[:-4] + "0000")
        assert await asyncio.wait_for(wrong.read_message(), 10) is None
        assert not e._link.connected
        threads = dr.thread_count()
        ws = await websocket_connect(url)
        page = Page(ws)
        e._has_visible_views = True  # what the page's views report over the comm
        await page.send("resize", width=SIZE, height=SIZE, pixel_ratio=1.0)
        await page.settle(e)
        assert e._link.connected and page.canvas.shape == (SIZE, SIZE, 4)
        np.testing.assert_array_equal(page.canvas, e._frame)
        rested = page.canvas.copy()

        await page.send("pointer_down", x=40.5, y=40.5, button=1, buttons=[1], modifiers=[])
        for k in range(1, 6):
            await page.send("pointer_move", x=40.5 + 3 * k, y=40.5 + 2 * k, button=1,
                            buttons=[1], modifiers=[])
            await page.frame()
            if threads > 1:  # a core for the browser while the button is down
                assert dr.thread_count() == threads - 1
        drag_frames = [f for f in page.frames if f["shadeedit"]["spp"] == 1]
        assert drag_frames  # re-shaded first passes, while the pointer moves
        # Only the changed rectangle travels: the sphere's, not the whole frame.
        assert any(0 < f["width"] * f["height"] < SIZE * SIZE for f in page.frames)
        await page.send("pointer_up", x=55.5, y=50.5, button=1, buttons=[], modifiers=[])
        await page.settle(e)
        assert dr.thread_count() == threads
        np.testing.assert_array_equal(page.canvas, e._frame)
        assert np.abs(page.canvas.astype(int) - rested).max() > 20  # the drag shows

        twin = se.Session(SPHERE_XML, width=SIZE, height=SIZE, **ORTHO)
        twin.drag_pixels((40, 40), (55, 50))
        assert e.session.edits.drags == twin.edits.drags
        # The page goes: the comm carries the frames again.
        ws.close()
        for _ in range(100):
            if not e._link.connected:
                break
            await asyncio.sleep(0.05)
        assert not e._link.connected and e._link_acked == e._rfb_frame_index
        e._link.stop()

    _run(main())


def test_outside_a_kernel_there_is_no_link(monkeypatch):
    with contextlib.redirect_stdout(io.StringIO()):
        e = Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4)
    assert e._shadeedit_link == "" and not e._link.connected


def test_the_link_can_be_turned_off(monkeypatch):
    monkeypatch.setenv("MI_SHADEEDIT_LINK", "0")

    async def main():
        with contextlib.redirect_stdout(io.StringIO()):
            return Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4)._shadeedit_link

    assert _run(main()) == ""


@pytest.mark.parametrize("reshade", [True, False])
def test_drag_frames_are_the_same_reshaded_or_rendered(reshade):
    # scenes/sphere.xml samples the light alone: a re-shaded first pass is mi.render's.
    with contextlib.redirect_stdout(io.StringIO()):
        e = Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4, **ORTHO)
        plain = Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4, **ORTHO)
    plain.reshade = False
    e.reshade = reshade
    for editor in (e, plain):
        editor.handle_event({"event_type": "pointer_down", "x": 40.5, "y": 40.5, "button": 1,
                             "modifiers": ()})
    for k in range(1, 4):
        frames = []
        for editor in (e, plain):
            editor.handle_event({"event_type": "pointer_move", "x": 40.5 + 4 * k,
                                 "y": 40.5 + 3 * k, "button": 1, "modifiers": ()})
            frames.append(editor.get_frame())
        assert e.frame_spp == plain.frame_spp == 1
        np.testing.assert_array_equal(*frames)
    assert (e._reshade is not None) == reshade and plain._reshade is None
    # Refinement starts from the re-shaded pass: the finished frames agree too.
    for editor in (e, plain):
        editor.handle_event({"event_type": "pointer_up", "x": 52.5, "y": 49.5, "button": 1,
                             "modifiers": ()})
        editor._moved_at = -np.inf
        while editor.frame_spp < editor.spp:
            frame = editor.get_frame()
        frames.append(frame)
    np.testing.assert_array_equal(frames[-2], frames[-1])


def test_over_the_link_a_hidpi_page_and_the_soundness_overlay_show_as_sent():
    from tornado.websocket import websocket_connect

    async def main():
        with contextlib.redirect_stdout(io.StringIO()):
            e = Editor(SPHERE_XML, size=(48, 40), spp=2, **ORTHO)
        page = Page(await websocket_connect(e._shadeedit_link))
        e._has_visible_views = True
        # A screen with 2 pixels a logical pixel: frames at 96x80, whole on a new size.
        await page.send("resize", width=48, height=40, pixel_ratio=2.0)
        await page.settle(e)
        assert page.canvas.shape == (80, 96, 4)
        np.testing.assert_array_equal(page.canvas, e._frame)
        # F: the overlay is drawn over a copy of the frame (not the progressive frame itself).
        e.drag_pixels((20.5, 18.5), (28.5, 22.5))
        await page.send("key_down", key="f", modifiers=[])
        await page.settle(e)
        assert e.soundness
        np.testing.assert_array_equal(page.canvas[..., :3], e._rfb_last_frame)
        assert (page.canvas[..., 3] == 255).all()
        assert not np.array_equal(page.canvas, e._frame)
        e._link.stop()

    _run(main())
