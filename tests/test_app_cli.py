"""``shadeedit edit``: starting, stopping and refusing, as a user meets them in a terminal.

The page itself is driven in a browser by tests/test_browser.py.
"""

import signal
import socket
import subprocess
import sys
import urllib.request

import pytest
from conftest import SPHERE_XML


def _start(*args, cwd):
    proc = subprocess.Popen([sys.executable, "-m", "mi_shadeedit.cli", "edit", *args,
                             "--no-browser"], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_it_prints_its_address_serves_the_page_and_stops_on_a_signal(tmp_path, signum):
    proc = _start(str(SPHERE_XML), "--size", "64x64", cwd=tmp_path)
    try:
        line = proc.stdout.readline()
        assert line.startswith("shadeedit: editing at http://127.0.0.1:"), line
        url = line.split(" at ")[1].strip()
        page = urllib.request.urlopen(url, timeout=30).read().decode()
        assert "editor.js" in page and "sphere.xml" in page
        with pytest.raises(urllib.error.HTTPError) as info:  # without the token: no page
            urllib.request.urlopen(url.split("?")[0], timeout=30)
        assert info.value.code == 403
    finally:
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "shadeedit: stopped" in out, out
    # Stopping is no error; the one line on stderr is the refused request without a token.
    (refused,) = err.splitlines()
    assert refused.startswith("shadeedit: refused GET / from 127.0.0.1: it lacks the editor's"
                              " token; open the address printed above"), err
    assert not (tmp_path / "sphere.edits.json").exists()  # nothing edited: nothing saved


@pytest.mark.parametrize("args, message", [
    (["missing.xml"], "scene file not found"),
    ([str(SPHERE_XML), "--size", "5000x5000"], "too large"),
    ([str(SPHERE_XML), "--edits", "missing.json"], "edit file not found"),
])
def test_bad_input_is_one_line(tmp_path, args, message):
    r = subprocess.run([sys.executable, "-m", "mi_shadeedit.cli", "edit", *args,
                        "--no-browser"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr


def test_a_port_in_use_is_one_line(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "mi_shadeedit.cli", "edit",
                            str(SPHERE_XML), "--port", str(port), "--no-browser"],
                           cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert f"cannot serve the editor on 127.0.0.1:{port}" in r.stderr


def test_a_scene_with_nothing_to_edit_says_so_at_once(tmp_path):
    import mi_shadeedit as se
    from mi_shadeedit.ui.app import App

    xml = tmp_path / "plain.xml"
    xml.write_text("""<scene version="3.0.0">
        <sensor type="perspective"><transform name="to_world">
            <lookat origin="0, -4, 0" target="0, 0, 0" up="0, 0, 1"/></transform>
            <film type="hdrfilm"><integer name="width" value="32"/>
            <integer name="height" value="32"/></film></sensor>
        <emitter type="constant"/>
        <shape type="sphere"><bsdf type="diffuse"/></shape>
    </scene>""")
    app = App(se.Session(xml), size=(32, 32), spp=1)
    assert "no shape with the shadeedit material" in app.message
    assert app.get_frame() is not None  # it still shows the scene (and orbits)
