"""The editor (the Jupyter widget; the app shares its core), driven by the page's messages.

The events are the dicts the editor's front end sends (logical pixels, y down); get_frame is
what it would display, and the pacer decides what is drawn when the page acknowledges frames.
Every gesture is compared with the Session API doing the same.
"""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SPHERE_XML

import mi_shadeedit as se
from mi_shadeedit.widget import BACKGROUND, Editor

SIZE = (96, 96)
# The far, narrow camera of test_drag: B shows what A showed, highlight included.
ORTHO = {"distance": 60, "fov": 2.2}


def _editor(**kw):
    return Editor(SPHERE_XML, **{"size": SIZE, "spp": 4, **ORTHO, **kw})


def _event(kind, x=0.0, y=0.0, button=1, modifiers=(), timestamp=0.0):
    return {"event_type": kind, "x": x, "y": y, "button": button, "buttons": (button,),
            "modifiers": modifiers, "time_stamp": timestamp, "timestamp": timestamp}


def _twin():
    return se.Session(SPHERE_XML, width=SIZE[0], height=SIZE[1], **ORTHO)


def _twin_render(s, azimuth=0.0, elevation=0.0):
    cam = s.camera(SIZE, azimuth, elevation, alpha=True)
    return s.render(spp=4, sensor=cam, background=BACKGROUND)


def _srgb8(linear):
    """The sRGB bytes of a linear image, rounded to nearest (float64 reference)."""
    x = np.clip(np.asarray(linear, np.float64), 0, 1)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.floor(y * 255 + 0.5).astype(np.uint8)


def _rest(e):
    """Let the pointer count as resting (as rest_seconds without a move would)."""
    e.gestures.moved_at = -np.inf


def _frames_until_done(e, limit=32):
    frames = []
    for _ in range(limit):
        _rest(e)
        frames.append((e.get_frame(), e.frame_spp, e.frame_spp >= e.spp))
        if e.frame_spp >= e.spp:
            break
    return frames


def test_a_mouse_drag_is_the_api_drag():
    e = _editor()
    e.drag_pixels((40.5, 40.5), (55.5, 50.5))  # the centres of pixels (40, 40) and (55, 50)
    twin = _twin()
    twin.drag_pixels((40, 40), (55, 50))
    assert e.session.edits.drags == twin.edits.drags
    np.testing.assert_array_equal(e.render(), _twin_render(twin))


def test_the_dragged_to_pixel_shows_what_the_grabbed_one_showed():
    e = _editor(spp=64)
    before = e.render()
    (ax, ay), (bx, by) = (47, 45), (70, 60)  # on the flank of the highlight
    e.drag_pixels((ax + 0.5, ay + 0.5), (bx + 0.5, by + 0.5))
    after = e.render()
    want = before[ay, ax, 0]
    assert abs(after[by, bx, 0] - want) <= 0.02 * want
    assert abs(before[by, bx, 0] - want) > 0.05 * want
    frame = e.get_frame()  # what the browser shows: sRGB bytes
    assert frame.dtype == np.uint8 and frame.shape == (*SIZE[::-1], 3)


def test_while_dragging_one_provisional_drag_follows_the_pointer_at_full_size():
    e = _editor()
    e.handle_event(_event("pointer_down", 40.5, 40.5))
    for x in (45, 50, 55):
        e.handle_event(_event("pointer_move", x + 0.5, 50.5))
        assert e.get_frame().shape == (96, 96, 3)  # the widget's own resolution, always
        assert len(e.session.edits) == 1  # replaced on every move, not stacked
        assert e.frame_spp == 1
    e.handle_event(_event("pointer_move", 40.5, 40.5))  # back where it started: no drag
    e.get_frame()
    assert len(e.session.edits) == 0
    e.handle_event(_event("pointer_move", 55.5, 50.5))
    e.handle_event(_event("pointer_up", 55.5, 50.5))
    assert len(e.session.edits) == 1 and not e.interacting
    assert e.get_frame().shape == (96, 96, 3)
    e.session.undo()
    assert e.session.redo() is not None and e.session.redo() is None  # nothing abandoned


def test_moves_are_coalesced_the_newest_is_drawn(monkeypatch):
    e = _editor()
    e.handle_event(_event("pointer_down", 40.5, 40.5))
    targets = []
    preview = e.gestures.drag.preview
    monkeypatch.setattr(e.gestures.drag, "preview", lambda p: (targets.append(p), preview(p))[1])
    for x in (44, 47, 51, 55):  # four moves reach the kernel while it renders
        e.handle_event(_event("pointer_move", x + 0.5, 50.5, timestamp=x))
    assert targets == [] and len(e.session.edits) == 0  # nothing applied yet
    e.get_frame()
    assert len(targets) == 1  # one edit step, to the newest position
    assert e.gestures.event_time == 55  # the frame answers the newest move
    e.handle_event(_event("pointer_up", 55.5, 50.5))
    twin = _twin()
    twin.drag_pixels((40, 40), (55, 50))
    assert e.session.edits.drags == twin.edits.drags


def test_frames_refine_to_spp_and_the_last_is_lossless():
    e = _editor(spp=8)
    frames = _frames_until_done(e)
    assert [spp for _, spp, _ in frames] == [1, 2, 4, 8]  # each pass doubles the samples
    assert [q for *_, q in frames] == [False] * 3 + [True]  # finished: lossless over the comm
    done, _, _ = frames[-1]
    _rest(e)
    np.testing.assert_array_equal(e.get_frame(), done)  # finished: the same frame again
    assert e.frame_spp == 8
    # Progressive passes average out: the refined frame is close to many samples, and
    # closer than the first pass (the silhouette's coverage, mostly).
    ref = _srgb8(e.render(spp=256, seed=99)).astype(float)
    err = [np.abs(f.astype(float) - ref).mean() for f, _, _ in frames]
    assert err[-1] < err[0] and err[-1] < 0.5


def test_a_pass_is_what_session_render_renders():
    e = _editor()
    frame = e.get_frame()  # the first pass: 1 spp, seed 0
    want = _srgb8(e.session.render(spp=1, seed=0, sensor=e.camera(),
                                   background=BACKGROUND))
    diff = np.abs(frame.astype(int) - want)
    assert diff.max() <= 1 and (diff > 0).mean() < 0.01  # float32 vs float64 rounding
    e = Editor(SPHERE_XML, size=SIZE, spp=4, background=None, **ORTHO)  # the scene's black
    want = _srgb8(e.session.render(spp=1, seed=0, sensor=e.camera()))
    assert np.abs(e.get_frame().astype(int) - want).max() <= 1


def test_the_frame_at_rest_is_reshaded_and_is_the_rendered_one():
    # After a drag the camera is the drag's: the first pass at rest is shaded from the
    # drag's view, not rendered, and is the rendered frame bit for bit (then undo and redo).
    frames = {}
    for reshade in (True, False):
        e = _editor()
        e.progressive.reshade = reshade
        e.get_frame()
        e.handle_event(_event("pointer_down", 40.5, 40.5))
        e.handle_event(_event("pointer_move", 55.5, 50.5))
        e.get_frame()
        e.handle_event(_event("pointer_move", 60.5, 52.5))
        e.get_frame()
        rendered = []
        e.progressive.render_pass = (lambda n, seed, f=e.progressive.render_pass, r=rendered:
                                     r.append(n) or f(n, seed))
        e.handle_event(_event("pointer_up", 60.5, 52.5))
        at_rest = e.get_frame(), e.frame_spp, list(rendered)
        e.handle_event({"event_type": "key_down", "key": "z", "modifiers": ("Control",)})
        undone = e.get_frame(), e.frame_spp, list(rendered)
        frames[reshade] = at_rest, undone
    for (frame, spp, _), (want, want_spp, _) in zip(frames[True], frames[False],
                                                   strict=True):
        assert spp == want_spp == 1
        np.testing.assert_array_equal(frame, want)
    assert frames[True][1][2] == [] and frames[False][1][2] == [1, 1]  # shaded, not rendered
    assert not np.array_equal(frames[True][0][0], frames[True][1][0])  # the edit showed


def test_a_pointer_that_rests_refines_with_the_button_down():
    e = _editor()
    e.rest_seconds = 3600.0  # however long a frame takes on a busy machine
    e.handle_event(_event("pointer_down", 40.5, 40.5))
    e.handle_event(_event("pointer_move", 55.5, 50.5))
    assert e.get_frame() is not None and e.frame_spp == 1
    # The pointer moved just now: no refinement pass yet, the kernel stays free for the next.
    assert e.get_frame() is None and e.frame_spp == 1
    frames = _frames_until_done(e)  # it rests: the exact lookup, then refined
    assert e.interacting and [spp for _, spp, _ in frames] in ([2, 4], [1, 2, 4])
    assert not e.session.unsettled
    assert len(e.session.edits) == 1
    e.handle_event(_event("pointer_up", 55.5, 50.5))  # release: nothing left to draw
    _rest(e)
    assert e.get_frame() is not None and e.frame_spp == 4


def test_one_frame_in_flight_a_new_one_once_the_page_showed_the_last(monkeypatch):
    """The pacer: a frame is drawn when asked for and the page acknowledged the last."""
    sent = []
    e = _editor()
    monkeypatch.setattr(e, "send", lambda content, buffers=None: sent.append(content))
    e.pacer.connected = True
    e.handle_event(_event("pointer_down", 40.5, 40.5, timestamp=10.0))
    e.handle_event(_event("pointer_move", 50.5, 45.5, timestamp=10.5))
    e.pacer._maybe_draw()
    frames = [m for m in sent if m["type"] == "frame"]
    assert [m["index"] for m in frames] == [1]
    assert (frames[0]["t"], frames[0]["spp"]) == (10.5, 1)  # the move it shows, page clock
    e.handle_event(_event("pointer_move", 55.5, 50.5, timestamp=11.0))
    e.pacer._maybe_draw()
    assert len([m for m in sent if m["type"] == "frame"]) == 1  # not acknowledged yet
    e.handle_message({"type": "ack", "index": 7})  # not a frame sent: ignored
    e.pacer._maybe_draw()
    assert len([m for m in sent if m["type"] == "frame"]) == 1
    e.handle_message({"type": "ack", "index": 1})
    e.pacer._maybe_draw()
    frames = [m for m in sent if m["type"] == "frame"]
    assert [m["index"] for m in frames] == [1, 2] and frames[1]["t"] == 11.0
    assert len(e.session.edits) == 1 and frames[1]["format"] == "jpeg"  # over the comm
    # The state goes with the frames: the tool, undo, the edit count (once released).
    e.handle_event(_event("pointer_up", 55.5, 50.5, timestamp=11.5))
    states = [m for m in sent if m["type"] == "state"]
    assert states and states[-1]["edits"] == 1 and states[-1]["can_undo"]
    # A page that reloads says hello: nothing is in flight to it, it gets a whole frame.
    e.pacer.requested = True
    e.handle_message({"type": "hello", "origin": "http://localhost:8888"})
    e.pacer._maybe_draw()
    assert [m["index"] for m in sent if m["type"] == "frame"] == [1, 2, 3]


def test_undo_and_redo_keys_restore_frames_exactly():
    e = _editor()
    first = e.get_frame()
    e.drag_pixels((40.5, 40.5), (55.5, 50.5))
    edited = e.get_frame()
    assert not np.array_equal(first, edited)
    e.handle_event({"event_type": "key_down", "key": "z", "modifiers": ("Control",)})
    np.testing.assert_array_equal(e.get_frame(), first)
    e.handle_event({"event_type": "key_down", "key": "Z", "modifiers": ("Control", "Shift")})
    np.testing.assert_array_equal(e.get_frame(), edited)
    e.handle_event({"event_type": "key_down", "key": "z", "modifiers": ("Meta",)})
    e.handle_event({"event_type": "key_down", "key": "y", "modifiers": ("Control",)})
    np.testing.assert_array_equal(e.get_frame(), edited)


def test_orbiting_keeps_the_edit_on_the_object():
    e = _editor(distance=4.5, fov=30)
    e.drag_pixels((40.5, 40.5), (55.5, 50.5))
    # Right-drag anywhere orbits: 20 px left and 10 px down.
    e.handle_event(_event("pointer_down", 60, 60, button=2))
    e.handle_event(_event("pointer_move", 40, 70, button=2))
    e.handle_event(_event("pointer_up", 40, 70, button=2))
    assert (e.azimuth, e.elevation) == (10.0, 5.0)
    assert len(e.session.edits) == 1
    twin = se.Session(SPHERE_XML, width=SIZE[0], height=SIZE[1])
    for g in e.session.edits.drags:
        twin.drag(g.source, g.target, kernel=g.kernel, radius=g.radius)
    np.testing.assert_array_equal(e.render(), _twin_render(twin, 10.0, 5.0))
    # A left-drag that starts off the object orbits too, and the orbit stops short of the pole.
    e.handle_event(_event("pointer_down", 1, 1))
    e.handle_event(_event("pointer_move", 1, 1000))
    e.handle_event(_event("pointer_up", 1, 1000))
    assert e.elevation == 85.0 and len(e.session.edits) == 1
    e.handle_event({"event_type": "key_down", "key": "r", "modifiers": ()})
    assert (e.azimuth, e.elevation) == (0.0, 0.0)


def test_the_browser_size_sets_the_frame_size():
    e = _editor()
    e.handle_event({"event_type": "resize", "width": 120, "height": 80, "pixel_ratio": 1})
    assert e.get_frame().shape == (80, 120, 3)
    e.drag_pixels((50.5, 40.5), (62.5, 45.5))  # positions scale with the widget
    assert len(e.session.edits) == 1


def test_frames_have_the_screen_resolution():
    e = _editor()
    e.handle_event({"event_type": "resize", "width": 96, "height": 96, "pixel_ratio": 2})
    assert e.get_frame().shape == (192, 192, 3)
    e.handle_event(_event("pointer_down", 40.5, 40.5))
    e.handle_event(_event("pointer_move", 55.5, 50.5))
    assert e.get_frame().shape == (192, 192, 3)  # dragging too
    e.handle_event(_event("pointer_up", 55.5, 50.5))
    twin = _twin()  # the same rays as at 96x96: positions are logical
    twin.drag_pixels((40, 40), (55, 50))
    np.testing.assert_allclose(np.array(e.session.edits.drags[0].source),
                               np.array(twin.edits.drags[0].source), atol=1e-6)
    np.testing.assert_allclose(np.array(e.session.edits.drags[0].target),
                               np.array(twin.edits.drags[0].target), atol=1e-6)
    # drag_scale < 1 trades the drag's frames for speed: smaller while the button is down.
    e = _editor(drag_scale=0.5)
    e.handle_event(_event("pointer_down", 40.5, 40.5))
    e.handle_event(_event("pointer_move", 55.5, 50.5))
    assert e.get_frame().shape == (48, 48, 3)
    e.handle_event(_event("pointer_up", 55.5, 50.5))
    assert e.get_frame().shape == (96, 96, 3) and e.frame_spp == 1  # rest size: starts over


def test_stray_and_failing_events_never_raise(monkeypatch):
    e = _editor()
    e.handle_event(_event("pointer_move", 10, 10))  # no button down: ignored
    e.handle_event(_event("pointer_up", 10, 10))
    e.handle_event({"event_type": "wheel", "dx": 0, "dy": 3})
    e.handle_event({"event_type": "key_down", "key": "x", "modifiers": ()})
    e.handle_event({"event_type": "char", "data": "r"})
    assert len(e.session.edits) == 0 and not e.interacting

    def broken(*args, **kwargs):
        raise se.ShadeEditError("no surface here")

    # A drag in progress whose next step fails: the image shows the stack as it is.
    e.handle_event(_event("pointer_down", 40.5, 40.5))
    e.handle_event(_event("pointer_move", 50.5, 45.5))
    e.get_frame()
    monkeypatch.setattr(e.gestures.drag, "preview", broken)
    e.handle_event(_event("pointer_move", 55.5, 50.5))
    assert e.get_frame() is not None  # the step fails inside the draw: still a frame
    assert e.message == "no surface here" and not e.interacting
    mesh = e.session.editable()
    shown = np.array(e.session.params[mesh.key_position]).reshape(-1, 3)
    want = mesh.field.evaluate(e.session.edits.drags, e.session.edits.mode)[0]
    np.testing.assert_allclose(shown, want, atol=1e-6)  # what the stack holds, nothing else
    monkeypatch.setattr(e.session, "pick", broken)
    e.handle_event(_event("pointer_down", 40.5, 40.5))
    assert not e.interacting
    # A render that fails is shown too, and gives no frame (rendered: not re-shaded from
    # the drag's view, which a frame at rest uses when the camera is the drag's).
    monkeypatch.setattr(e.progressive, "reshade", False)
    monkeypatch.setattr(e.progressive, "render_pass", broken)
    e.handle_event({"event_type": "key_down", "key": "r", "modifiers": ()})
    e.gestures.message = ""
    assert e.get_frame() is None and e.message == "no surface here"


@pytest.mark.parametrize("kw, match", [({"size": (4, 4)}, "size"), ({"size": 5}, "size"),
                                       ({"spp": 0}, "spp"), ({"drag_scale": 0}, "drag_scale"),
                                       ({"background": -1}, "background"),
                                       ({"kernel": "gauss"}, "kernel"),
                                       ({"radius": -1.0}, "radius"),
                                       ({"size": (10**6, 10**6)}, "too large: at most"),
                                       ({"size": (3000, 3000)}, "too large: at most")])
def test_bad_settings_are_one_line_errors(kw, match):
    with pytest.raises(se.ShadeEditError, match=match):
        Editor(SPHERE_XML, **kw)


def test_a_bad_scene_is_a_one_line_error(tmp_path):
    with pytest.raises(se.ShadeEditError, match="not found"):
        Editor(tmp_path / "missing.xml")


def test_kernel_and_radius_reach_every_drag():
    e = _editor(kernel="inverse", radius=0.25)
    e.drag_pixels((40.5, 40.5), (55.5, 50.5))
    (drag,) = e.session.edits.drags
    assert (drag.kernel, drag.radius) == ("inverse", 0.25)


def test_a_session_can_be_handed_over():
    s = _twin()
    e = Editor(s, size=SIZE, spp=4)
    e.drag_pixels((40.5, 40.5), (55.5, 50.5))
    assert e.session is s and len(s.edits) == 1


def test_the_widget_and_the_app_load_one_front_end_module(tmp_path):
    from mi_shadeedit.ui.app import STATIC

    source = (STATIC / "editor.js").read_text()
    assert str(Editor._esm) == source  # the widget's module is the file, as the app serves it
    assert "export default { render }" in source and "export function mount" in source
    assert "/static/editor.js" in (STATIC / "index.html").read_text()
    # The module parses (node ships with Playwright, the test extra).
    node = shutil.which("node")
    try:
        import playwright

        bundled = Path(playwright.__file__).parent / "driver" / "node"
        node = str(bundled) if bundled.exists() else node
    except ImportError:
        pass
    if node is None:
        pytest.fail("no node to check the JavaScript with (Playwright ships one)")
    module = tmp_path / "editor.mjs"
    module.write_text(source)
    subprocess.run([node, "--check", str(module)], check=True, capture_output=True)


def _gesture(e, key, start, end):
    e.handle_event({"event_type": "key_down", "key": key, "modifiers": ()})
    e.handle_event(_event("pointer_down", *start))
    e.handle_event(_event("pointer_move", *end))
    e.handle_event(_event("pointer_up", *end))
    return e.session.edits.drags[-1] if e.session.edits.drags else None


def test_operator_tools_make_operator_edits_from_the_pointer():
    from mi_shadeedit.edits import Rotate, Scale, Split, Square

    e = _editor()
    grab = (40.5, 40.5)
    scale = _gesture(e, "s", grab, (40.5, 10.5))  # 30 px up: the factor doubles every 60
    assert isinstance(scale, Scale) and abs(scale.factor - 2 ** 0.5) < 1e-9
    assert np.allclose(scale.center, e.session.pick(*e.gestures.pixel(*grab),
                                                     sensor=e.camera(False)).point)
    shrink = _gesture(e, "s", grab, (40.5, 70.5))
    assert isinstance(shrink, Scale) and shrink.factor < 1
    turn = _gesture(e, "t", grab, (60.5, 40.5))  # 20 px right: 20 degrees
    assert isinstance(turn, Rotate) and turn.angle == 20
    split = _gesture(e, "p", grab, (50.5, 40.5))
    assert isinstance(split, Split) and split.separation > 0
    square = _gesture(e, "q", grab, (52.5, 46.5))
    assert isinstance(square, Square) and 0 < square.strength <= 1
    assert e.tool == "square" and e.session.edit_count == 5
    # Ordinary edits: undo takes them back one by one, and D goes back to dragging.
    e.undo()
    assert e.session.edit_count == 4
    drag = _gesture(e, "d", grab, (50.5, 45.5))
    assert isinstance(drag, se.Drag) and e.session.edit_count == 5
    assert np.isfinite(e.render()).all()


def test_the_editor_edits_the_object_under_the_pointer_and_orbits_about_it():
    pair = ROOT / "scenes" / "knot_torus.xml"
    e = Editor(pair, size=(96, 64), spp=1)
    s = e.session
    # The editor picks in its own frames: find a pixel on each object.
    spots = {}
    for y in range(4, 60, 3):
        for x in range(4, 92, 3):
            p = s.pick(*e.gestures.pixel(x, y), sensor=e.camera(False))
            if p is not None and p.shape not in spots:
                spots[p.shape] = (x + 0.5, y + 0.5)
    assert set(spots) == {"knot", "torus"}
    x, y = spots["torus"]
    e.drag_pixels((x, y), (x - 3, y + 4))
    assert len(s.editable("torus").edits) == 1 and len(s.editable("knot").edits) == 0
    assert np.allclose(e.orbit_center, s.center("torus"))
    x, y = spots["knot"]
    e.drag_pixels((x, y), (x + 3, y - 2))
    assert len(s.editable("knot").edits) == 1 and np.allclose(e.orbit_center, s.center("knot"))
    # Orbiting turns about the knot now, from the view shown when it was picked.
    before = np.array(e.camera(False).world_transform().matrix).reshape(4, 4)
    e.handle_event(_event("pointer_down", 2, 2, button=2))
    e.handle_event(_event("pointer_move", 22, 2, button=2))
    e.handle_event(_event("pointer_up", 22, 2, button=2))
    after = np.array(e.camera(False).world_transform().matrix).reshape(4, 4)
    c = s.center("knot")
    assert abs(np.linalg.norm(after[:3, 3] - c) - np.linalg.norm(before[:3, 3] - c)) < 1e-4
    assert not np.allclose(after[:3, 3], before[:3, 3])


def test_the_soundness_overlay_shows_a_fold_in_red():
    e = _editor()
    plain = e.get_frame()
    e.handle_event({"event_type": "key_down", "key": "f", "modifiers": ()})
    assert e.soundness
    # A drag far longer than r / 2.1 folds the lookup over: red appears on the sphere.
    e.session.drag((-0.2, -0.95, 0.2), (0.2, -0.95, -0.2), radius=0.5)
    e._changed()
    shown = e.get_frame().astype(int)
    red = (shown[..., 0] > shown[..., 1] + 40) & (shown[..., 0] > shown[..., 2] + 40)
    assert red.sum() > 3
    e.handle_event({"event_type": "key_down", "key": "f", "modifiers": ()})
    assert not e.soundness and e.get_frame().shape == plain.shape


def test_an_unknown_tool_is_one_clear_error():
    e = _editor()
    e.tool = "rotate"
    with pytest.raises(se.ShadeEditError, match="unknown tool 'turn'; use one of drag, scale"):
        e.tool = "turn"
    assert e.tool == "rotate"


@pytest.mark.parametrize(("name", "value"), [
    ("spp", 0), ("spp", 2.5), ("spp", "4"), ("drag_spp", -1), ("drag_scale", 0),
    ("drag_scale", 1.5), ("reshade", "bogus"), ("reshade", 1), ("tool", None),
    ("elevation", 90), ("azimuth", "x")])
def test_settings_changed_after_construction_are_checked_too(name, value):
    e = _editor()
    before = getattr(e, name)
    with pytest.raises(se.ShadeEditError, match=name if name != "tool" else "unknown tool"):
        setattr(e, name, value)
    assert getattr(e, name) == before
    assert e.get_frame() is not None  # still draws


def test_the_warm_up_drag_leaves_no_trace():
    """Before the first drag the editor compiles a drag's kernels off the record: the scene,
    its edits, undo and redo, and every pixel stay as they were."""
    from mi_shadeedit.ui.core import warm_up

    e = _editor(distance=4.5, fov=30)
    e.drag_pixels((40.5, 40.5), (55.5, 50.5))
    e.drag_pixels((50.5, 50.5), (45.5, 60.5))
    e.undo()  # one edit to redo
    _rest(e)
    frames = _frames_until_done(e)
    drags = list(e.session.edits.drags)
    warm_up(e)
    assert e.progressive.prepare() is False  # warm_up traced the view already
    assert e.session.edits.drags == drags and e.session.edit_count == 1
    e._changed()
    np.testing.assert_array_equal(_frames_until_done(e)[-1][0], frames[-1][0])
    e.redo()
    assert len(e.session.edits.drags) == 2
    # The drag after it starts from the view traced at rest: its frame is the rendered one.
    e.handle_event(_event("pointer_down", 40.5, 40.5))
    e.handle_event(_event("pointer_move", 48.5, 44.5))
    reshaded = e.get_frame()
    assert e.frame_spp == 1
    e.reshade = False
    e._changed()
    np.testing.assert_array_equal(e.get_frame(), reshaded)


def test_render_is_not_given_a_file_name():
    e = _editor()
    with pytest.raises(se.ShadeEditError, match="interacting must be True, False or None"):
        e.render("x.png")
