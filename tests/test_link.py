"""The editor's transport (mi_shadeedit.ui.transport): a WebSocket client plays the page.

The client speaks what the front end (mi_shadeedit/ui/static/editor.js) speaks: events as
JSON text, frames back as changed rectangles of raw RGBA that it puts together as the page's
canvas does, an acknowledgement after each. The page's canvas must end up exactly the
editor's frame, and the gesture must be the Session API's drag. Both front ends are driven:
the Jupyter widget's direct link and the standalone app.
"""

import asyncio
import json

import drjit as dr
import numpy as np
import pytest
from conftest import SPHERE_XML

import mi_shadeedit as se
from mi_shadeedit.ui.app import App
from mi_shadeedit.ui.transport import changed_rect, frame_message, read_frame_message
from mi_shadeedit.widget import Editor

SIZE = 96
ORTHO = {"distance": 60, "fov": 2.2}
ORIGIN = "http://localhost:8888"  # the Jupyter page's origin, as its hello says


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
    """What the front end does with the socket: frames onto a canvas, acknowledged."""

    def __init__(self, ws):
        self.ws, self.canvas, self.frames, self.states = ws, None, [], []

    async def send(self, kind, **event):
        await self.ws.write_message(json.dumps({"type": kind, "timestamp": 0.0, **event}))

    async def hello(self, width=SIZE, height=SIZE, ratio=1.0):
        await self.send("resize", width=width, height=height, pixel_ratio=ratio)
        await self.send("hello", origin=ORIGIN)

    async def frame(self, timeout=20.0):
        while True:
            message = await asyncio.wait_for(self.ws.read_message(), timeout)
            assert message is not None, "the socket closed"
            if isinstance(message, str):
                self.states.append(json.loads(message))
                continue
            header, pixels = read_frame_message(message)
            break
        assert header["format"] == "raw"
        w, h = header["frame_width"], header["frame_height"]
        if self.canvas is None or self.canvas.shape[:2] != (h, w):
            assert (header["x"], header["y"], header["width"], header["height"]) == (0, 0, w, h)
            self.canvas = np.zeros((h, w, 4), np.uint8)
        x, y, rw, rh = header["x"], header["y"], header["width"], header["height"]
        self.canvas[y:y + rh, x:x + rw] = np.frombuffer(pixels, np.uint8).reshape(rh, rw, 4)
        self.frames.append(header)
        await self.send("ack", index=header["index"])
        return header

    async def settle(self, editor, timeout=30.0):
        """Frames until the editor's frame is finished (its spp) and shown."""
        while True:
            header = await self.frame(timeout)
            if header["spp"] >= editor.spp and header["index"] == editor.pacer.sent:
                return header


def _run(coro):
    return asyncio.run(asyncio.wait_for(coro, 120))


def _linked_editor(monkeypatch, **kw):
    """An Editor whose page said hello over the comm; returns it and the link's URL."""
    e = Editor(SPHERE_XML, **{"size": (SIZE, SIZE), "spp": 4, **ORTHO, **kw})
    sent = []
    monkeypatch.setattr(e, "send", lambda content, buffers=None: sent.append(content))
    e._comm_message(e, {"type": "hello", "origin": ORIGIN, "want_link": True}, [])
    (link,) = [m for m in sent if m["type"] == "link"]
    return e, link["url"], sent


async def _connect(url, origin=ORIGIN):
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    return await websocket_connect(HTTPRequest(url, headers={"Origin": origin}))


def test_a_drag_over_the_link_shows_the_editors_frames_and_is_the_api_drag(monkeypatch):
    async def main():
        e, url, comm = _linked_editor(monkeypatch)
        assert url.startswith("ws://127.0.0.1:")
        # A wrong token is refused: the socket closes without a frame.
        wrong = await _connect(url[:-4] + "0000")
        assert await asyncio.wait_for(wrong.read_message(), 10) is None
        assert not e.linked
        threads = dr.thread_count()
        page = Page(await _connect(url))
        await page.hello()
        await page.settle(e)
        assert e.linked and page.canvas.shape == (SIZE, SIZE, 4)
        np.testing.assert_array_equal(page.canvas, e.progressive.frame)
        rested = page.canvas.copy()

        await page.send("pointer_down", x=40.5, y=40.5, button=1, modifiers=[])
        for k in range(1, 6):
            await page.send("pointer_move", x=40.5 + 3 * k, y=40.5 + 2 * k, button=1,
                            modifiers=[])
            await page.frame()
            if threads > 1:  # a core for the browser while the button is down
                assert dr.thread_count() == threads - 1
        assert [f for f in page.frames if f["spp"] == 1]  # first passes while it moves
        # Only the changed rectangle travels: the sphere's, not the whole frame.
        assert any(0 < f["width"] * f["height"] < SIZE * SIZE for f in page.frames)
        await page.send("pointer_up", x=55.5, y=50.5, button=1, modifiers=[])
        await page.settle(e)
        assert dr.thread_count() == threads
        np.testing.assert_array_equal(page.canvas, e.progressive.frame)
        assert np.abs(page.canvas.astype(int) - rested).max() > 20  # the drag shows
        assert page.states[-1]["edits"] == 1 and page.states[-1]["can_undo"]

        twin = se.Session(SPHERE_XML, width=SIZE, height=SIZE, **ORTHO)
        twin.drag_pixels((40, 40), (55, 50))
        assert e.session.edits.drags == twin.edits.drags

        # The page reloads: its socket closes, a new page connects and says hello. It gets
        # a whole frame, and its moves are applied.
        page.ws.close()
        again = Page(await _connect(url))
        await again.hello()
        await again.settle(e)
        np.testing.assert_array_equal(again.canvas, e.progressive.frame)
        await again.send("key_down", key="z", modifiers=["Control"])
        await again.settle(e)
        np.testing.assert_array_equal(again.canvas, rested)  # undo: the frame before
        await again.send("pointer_down", x=40.5, y=40.5, button=1, modifiers=[])
        await again.send("pointer_move", x=50.5, y=45.5, button=1, modifiers=[])
        await again.send("pointer_up", x=50.5, y=45.5, button=1, modifiers=[])
        await again.settle(e)
        assert len(e.session.edits) == 1 and not np.array_equal(again.canvas, rested)
        # The page goes: the comm carries the frames again, from a whole one.
        comm.clear()
        again.ws.close()
        for _ in range(100):
            if comm:
                break
            await asyncio.sleep(0.05)
        assert not e.linked and comm[0]["type"] == "frame" and comm[0]["width"] == SIZE
        e.close()

    _run(main())


def test_a_foreign_origin_is_refused(monkeypatch):
    from tornado.httpclient import HTTPClientError
    from tornado.websocket import WebSocketClosedError

    async def main():
        e, url, _ = _linked_editor(monkeypatch)
        for origin in ("http://evil.example", "http://localhost:9999", "null"):
            with pytest.raises((HTTPClientError, WebSocketClosedError)):
                await _connect(url, origin=origin)
        assert not e.linked
        page = Page(await _connect(url))  # the page that asked for the link still may
        await page.hello()
        await page.frame()
        assert e.linked
        e.close()

    _run(main())


def test_a_saved_widget_state_holds_no_token(monkeypatch):
    async def main():
        e, url, _ = _linked_editor(monkeypatch)
        token = e._link.token
        assert token in url
        state = json.dumps(e.get_state(), default=str)
        assert token not in state and "ws://" not in state
        e.close()

    _run(main())


def test_an_oversized_view_is_refused_with_one_message(monkeypatch):
    async def main():
        e, url, _ = _linked_editor(monkeypatch)
        page = Page(await _connect(url))
        await page.hello()
        await page.settle(e)
        for width, height, ratio in ((6000, 6000, 1), (2000, 2000, 4), (1e9, 10, 1)):
            await page.send("resize", width=width, height=height, pixel_ratio=ratio)
            await page.send("key_down", key="r", modifiers=[])  # a frame comes after it
            await page.settle(e)
            assert "too large: at most 4,194,304 pixels" in page.states[-1]["message"]
            assert page.canvas.shape == (SIZE, SIZE, 4)  # the view as it was
        e.close()

    _run(main())


def test_outside_a_kernel_there_is_no_link(monkeypatch):
    e = Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4)
    sent = []
    monkeypatch.setattr(e, "send", lambda content, buffers=None: sent.append(content))
    e._comm_message(e, {"type": "hello", "origin": ORIGIN, "want_link": True}, [])
    assert not [m for m in sent if m["type"] == "link"] and e._link is None


def test_the_link_can_be_turned_off(monkeypatch):
    monkeypatch.setenv("MI_SHADEEDIT_LINK", "0")

    async def main():
        e = Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4)
        sent = []
        monkeypatch.setattr(e, "send", lambda content, buffers=None: sent.append(content))
        e._comm_message(e, {"type": "hello", "origin": ORIGIN, "want_link": True}, [])
        e.pacer._maybe_draw()
        return sent

    sent = _run(main())
    assert not [m for m in sent if m["type"] == "link"]
    assert [m["format"] for m in sent if m["type"] == "frame"] == ["jpeg"]  # over the comm


@pytest.mark.parametrize("reshade", [True, False])
def test_drag_frames_are_the_same_reshaded_or_rendered(reshade):
    # scenes/sphere.xml samples the light alone: a re-shaded first pass is mi.render's.
    e = Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4, **ORTHO)
    plain = Editor(SPHERE_XML, size=(SIZE, SIZE), spp=4, **ORTHO)
    plain.reshade = False
    e.reshade = reshade
    for editor in (e, plain):
        editor.handle_event({"type": "pointer_down", "x": 40.5, "y": 40.5, "button": 1,
                             "modifiers": ()})
    for k in range(1, 4):
        frames = []
        for editor in (e, plain):
            editor.handle_event({"type": "pointer_move", "x": 40.5 + 4 * k,
                                 "y": 40.5 + 3 * k, "button": 1, "modifiers": ()})
            frames.append(editor.get_frame())
        assert e.frame_spp == plain.frame_spp == 1
        np.testing.assert_array_equal(*frames)
    assert (e.progressive._reshade is not None) == reshade
    assert plain.progressive._reshade is None
    # Refinement starts from the re-shaded pass: the finished frames agree too.
    for editor in (e, plain):
        editor.handle_event({"type": "pointer_up", "x": 52.5, "y": 49.5, "button": 1,
                             "modifiers": ()})
        editor.gestures.moved_at = -np.inf
        while editor.frame_spp < editor.spp:
            frame = editor.get_frame()
        frames.append(frame)
    np.testing.assert_array_equal(frames[-2], frames[-1])


def test_over_the_link_a_hidpi_page_and_the_soundness_overlay_show_as_sent(monkeypatch):
    async def main():
        e, url, _ = _linked_editor(monkeypatch, size=(48, 40), spp=2)
        page = Page(await _connect(url))
        # A screen with 2 pixels a logical pixel: frames at 96x80, whole on a new size.
        await page.hello(48, 40, 2.0)
        await page.settle(e)
        assert page.canvas.shape == (80, 96, 4)
        np.testing.assert_array_equal(page.canvas, e.progressive.frame)
        # F: the overlay is drawn over a copy of the frame (not the progressive frame itself).
        e.drag_pixels((20.5, 18.5), (28.5, 22.5))
        await page.send("key_down", key="f", modifiers=[])
        await page.settle(e)
        assert e.soundness and (page.canvas[..., 3] == 255).all()
        assert not np.array_equal(page.canvas, e.progressive.frame)
        e.close()

    _run(main())


def test_the_app_serves_its_page_and_socket_to_its_own_origin_only(tmp_path):
    from tornado.httpclient import AsyncHTTPClient, HTTPClientError

    async def main():
        app = App(se.Session(SPHERE_XML, **ORTHO), size=(SIZE, SIZE), spp=2,
                  edits_path=tmp_path / "e.json", render_path=tmp_path / "r.png")
        app.start()
        client = AsyncHTTPClient()
        page_html = (await client.fetch(app.url)).body.decode()
        assert app.server.url in page_html and "/static/editor.js" in page_html
        with pytest.raises(HTTPClientError) as info:
            await client.fetch(app.url.split("?")[0])  # no token: no page
        assert info.value.code == 403
        js = await client.fetch(f"http://127.0.0.1:{app.server.port}/static/editor.js")
        assert b"export function mount" in js.body
        with pytest.raises(HTTPClientError):
            await _connect(app.server.url, origin=ORIGIN)  # not the app's own page
        page = Page(await _connect(app.server.url,
                                   origin=f"http://127.0.0.1:{app.server.port}"))
        await page.hello()
        await page.settle(app)
        np.testing.assert_array_equal(page.canvas, app.progressive.frame)
        # The page's commands: a drag, save, undo, load (the drag is back), a render.
        app.drag_pixels((40.5, 40.5), (55.5, 50.5))
        await page.send("command", name="save", path=str(tmp_path / "e.json"))
        await page.send("command", name="undo")
        await page.settle(app)
        assert len(app.session.edits) == 0
        await page.send("command", name="load", path=str(tmp_path / "e.json"))
        await page.settle(app)
        assert len(app.session.edits) == 1 and not app.unsaved
        await page.send("command", name="render", path=str(tmp_path / "r.png"), spp=2)
        await page.send("command", name="load", path=str(tmp_path / "missing.json"))
        await page.send("key_down", key="r", modifiers=[])
        await page.settle(app)
        assert (tmp_path / "r.png").is_file()
        messages = [(s.get("message"), s.get("notice")) for s in page.states]
        assert any(n and n.startswith("wrote") for _, n in messages)
        assert any(m and "not found" in m for m, _ in messages)
        app.stop()

    _run(main())


def test_a_page_that_goes_while_a_frame_is_on_its_way_is_let_go_quietly():
    """The write of a frame fails after ``write_message`` returned (the page closed while it
    was on its way): the server lets the page go, and nothing is left unread for asyncio to
    print as "Task exception was never retrieved" with a traceback."""
    from tornado.websocket import WebSocketClosedError

    from mi_shadeedit.ui.transport import Server

    closed = []
    server = Server(lambda message: None, on_close=lambda: closed.append(True))

    class Page:
        def write_message(self, message, binary=False):
            self.sent = asyncio.get_running_loop().create_future()
            return self.sent

    async def main():
        page = Page()
        server.socket = page
        unread = []
        asyncio.get_running_loop().set_exception_handler(lambda loop, ctx: unread.append(ctx))
        assert server.send(b"frame")
        page.sent.set_exception(WebSocketClosedError())
        await asyncio.sleep(0)  # the done-callback runs
        del page
        import gc

        gc.collect()  # an exception never retrieved is reported when its future goes
        await asyncio.sleep(0)
        return unread

    unread = asyncio.run(main())
    assert server.socket is None and closed == [True]
    assert unread == []


def test_a_drag_in_progress_when_the_app_stops_is_saved(tmp_path):
    """The editor stops (Ctrl-C) with the button still down: the drag is kept as the page
    showed it and saved to the edit file, and the line says how many edits it saved."""
    import io
    import signal
    import threading

    from mi_shadeedit.ui.app import serve

    app = App(se.Session(SPHERE_XML, **ORTHO), size=(SIZE, SIZE), spp=2,
              edits_path=tmp_path / "e.json", render_path=tmp_path / "r.png")
    for kind, xy in (("pointer_down", (40.5, 40.5)), ("pointer_move", (55.5, 50.5))):
        app.handle_event({"type": kind, "x": xy[0], "y": xy[1], "button": 1, "modifiers": ()})
    app.gestures.flush()  # the move is applied, as the next frame would have done
    shown = app.gestures.drag.drag
    assert shown is not None and app.gestures.gesture == "drag"  # the button is down
    out = io.StringIO()
    timer = threading.Timer(1.0, lambda: signal.raise_signal(signal.SIGINT))
    timer.start()
    try:
        serve(app, open_browser=False, out=out)
    finally:
        timer.cancel()
    lines = out.getvalue().splitlines()
    assert lines[-2:] == ["shadeedit: stopped",
                          f"shadeedit: saved the 1 edit to {tmp_path / 'e.json'} (there were"
                          " unsaved changes)"], lines
    saved = se.load_edits(tmp_path / "e.json")
    assert len(saved) == 1
    np.testing.assert_allclose(saved.drags[0].target, shown.target)
    np.testing.assert_allclose(saved.drags[0].source, shown.source)
