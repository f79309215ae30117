"""Ctrl-C, the progress bar and SIGTERM (issue 7, sections 2 and 3).

- A large render (768x768, 1024 spp under ``path``) shows its progress bar within about a
  second of starting to render, and SIGINT (SIGTERM) ends it within about a second: exit
  status 130 (143), one line, no output file.
- SIGTERM (or Ctrl-C) while an image is being written leaves no ``.shadeedit-*`` file and the
  old output unchanged.
- :func:`mi_shadeedit.rendering.render_passes` sizes passes by time, keeps seeds in uint32 and
  averages passes by their spp.
- Ctrl-C while the ``shadeedit`` command is still starting (Python's start-up, the imports of
  Dr.Jit and Mitsuba) is one line and status 130 too (issue 13), not a traceback or a
  ``Fatal Python error``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from conftest import ROOT

import mi_shadeedit.cli as cli
from mi_shadeedit import fileio, rendering

AREA_XML = ROOT / "scenes" / "sphere_area.xml"
BIG = ["--resolution", "768x768"]
#: How long after the signal (or the start of the render) things must happen, in seconds.
RESPONSE = 1.5



def _as_a_shell_starts_it():
    """In the child: SIGINT at its default and unblocked, as a shell starts a command (a full
    run of the suite once left this process's children ignoring it; see conftest)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _popen(*args, **kwargs):
    return subprocess.Popen(*args, preexec_fn=_as_a_shell_starts_it, **kwargs)


def _run(*args, **kwargs):
    return subprocess.run(*args, preexec_fn=_as_a_shell_starts_it, **kwargs)

def visible_lines(err: str) -> list[str]:
    """The lines a terminal would show: what follows each line's last carriage return."""
    return [ln.rsplit("\r", 1)[-1].strip() for ln in err.split("\n") if ln.rsplit("\r", 1)[-1]
            .strip()]


class StderrReader:
    """Collects a process's stderr in a thread, noting when the text first matched a word."""

    def __init__(self, proc):
        self.proc, self.text, self.first = proc, "", {}
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        while chunk := os.read(self.proc.stderr.fileno(), 4096):
            self.text += chunk.decode(errors="replace")
            if "spp" in self.text and "bar" not in self.first:
                self.first["bar"] = time.monotonic()

    def wait_for(self, key: str, timeout: float) -> float | None:
        end = time.monotonic() + timeout
        while time.monotonic() < end and key not in self.first and self.proc.poll() is None:
            time.sleep(0.02)
        return self.first.get(key)


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "mi_shadeedit.cli", "render", str(AREA_XML), *BIG, *args]


@pytest.fixture(scope="module")
def startup_seconds(tmp_path_factory) -> float:
    """Wall time of a 1-spp render of the large size: start-up, scene load, one pass, write.

    It also leaves the kernels in the cache, so the timed render below does not compile.
    """
    out = tmp_path_factory.mktemp("warm") / "warm.exr"
    t0 = time.monotonic()
    warm = _run(_command("--spp", "1", "-o", str(out)), capture_output=True,
                          text=True, timeout=300)
    assert warm.returncode == 0, warm.stderr
    return time.monotonic() - t0


@pytest.mark.parametrize("signum, status, message", [
    (signal.SIGINT, 130, "shadeedit: interrupted; nothing was written"),
    (signal.SIGTERM, 143, "shadeedit: terminated; nothing was written"),
], ids=["SIGINT", "SIGTERM"])
def test_large_render_responds_within_a_second(tmp_path, startup_seconds, signum, status,
                                               message):
    """768x768 at 1024 spp under path: the bar shows at once, a signal ends it at once."""
    out = tmp_path / "big.png"
    start = time.monotonic()
    proc = _popen(_command("--spp", "1024", "-o", str(out)), stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE, cwd=tmp_path)
    reader = StderrReader(proc)
    try:
        bar = reader.wait_for("bar", startup_seconds + RESPONSE + 5)
        assert bar is not None, reader.text
        assert bar - start < startup_seconds + RESPONSE, (bar - start, startup_seconds)
        time.sleep(RESPONSE)  # well into the render (the whole of it takes minutes)
        assert proc.poll() is None, reader.text
        sent = time.monotonic()
        proc.send_signal(signum)
        code = proc.wait(timeout=60)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.thread.join(timeout=5)
    assert code == status, reader.text
    assert took < RESPONSE, took
    assert "Traceback" not in reader.text
    assert visible_lines(reader.text) == [message]
    assert proc.stdout.read() == b""  # nor Mitsuba's "winding down" warning
    assert sorted(p.name for p in tmp_path.iterdir()) == []


_BLOCKING_WRITER = """
import sys, time
from mi_shadeedit import fileio
try:
    with fileio.atomic_output(sys.argv[1]) as tmp:
        with open(tmp, "wb") as f:
            f.write(b"partial")
        print(tmp, flush=True)
        time.sleep(60)
except fileio.Terminated:
    sys.exit(143)
"""


def test_sigterm_while_writing_leaves_nothing(tmp_path):
    out = tmp_path / "out.png"
    out.write_bytes(b"precious")
    proc = _popen([sys.executable, "-c", _BLOCKING_WRITER, str(out)],
                            stdout=subprocess.PIPE, text=True)
    try:
        tmp = proc.stdout.readline().strip()
        assert os.path.basename(tmp).startswith(fileio.TEMP_PREFIX)
        assert os.path.exists(tmp)  # the writer is in the middle of writing
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 143
    finally:
        if proc.poll() is None:
            proc.kill()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]
    assert out.read_bytes() == b"precious"


@pytest.mark.parametrize("signum, status, words", [
    (signal.SIGTERM, 143, "terminated"),
    (signal.SIGINT, 130, "interrupted"),
], ids=["SIGTERM", "SIGINT"])
def test_signal_during_the_cli_image_write(tmp_path, capsys, monkeypatch, signum, status, words):
    """The command's own write, interrupted: one line, the old output kept, no temp file."""
    out = tmp_path / "out.png"
    out.write_bytes(b"precious")

    def writer(path, image, write_async=False):
        with open(path, "wb") as f:
            f.write(b"partial")
        os.kill(os.getpid(), signum)  # handled in this thread before kill() returns
        time.sleep(5)  # not reached: the handler raises
        raise AssertionError("the signal was not handled")

    monkeypatch.setattr(mi.util, "write_bitmap", writer)
    before = signal.getsignal(signal.SIGTERM)
    code = cli.main(["render", str(ROOT / "scenes" / "sphere.xml"), "--spp", "1",
                     "--resolution", "8x8", "-o", str(out)])
    assert code == status
    assert signal.getsignal(signal.SIGTERM) == before  # the handler was restored
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]
    assert out.read_bytes() == b"precious"


@pytest.mark.parametrize("signum, status, words", [
    (signal.SIGTERM, 143, "terminated"),
    (signal.SIGINT, 130, "interrupted"),
], ids=["SIGTERM", "SIGINT"])
def test_signal_inside_a_drjit_custom_operation(tmp_path, capsys, monkeypatch, signum, status,
                                                words):
    """A signal that lands inside Mitsuba's render op reaches us as a RuntimeError that Dr.Jit
    raised from it: still the signal's status and line, not 'error'."""
    out = tmp_path / "out.png"

    class Op(dr.CustomOp):
        def eval(self, x):
            os.kill(os.getpid(), signum)  # handled here: the handler raises inside the op
            time.sleep(5)
            raise AssertionError("the signal was not handled")

    def render(*args, **kwargs):
        return dr.custom(Op, mi.Float(1))

    monkeypatch.setattr(mi, "render", render)
    code = cli.main(["render", str(ROOT / "scenes" / "sphere.xml"), "--spp", "1",
                     "--resolution", "8x8", "-o", str(out)])
    assert code == status
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if "shadeedit:" in ln]
    assert len(err) == 1 and words in err[0], err
    assert not out.exists()


# ------------------------------------------------------------ while starting
#: When Ctrl-C comes, in seconds after the command started: Python's own start-up, the imports
#: of Dr.Jit and Mitsuba, loading the scene (the render itself starts after about 0.7 s here).
STARTUP_DELAYS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)


def _console_script() -> str:
    """The installed ``shadeedit`` command beside this interpreter."""
    found = shutil.which("shadeedit", path=str(Path(sys.executable).parent))
    if found is None:
        pytest.skip("the shadeedit console script is not installed (pip install -e .)")
    return found


@pytest.mark.parametrize("delay", STARTUP_DELAYS)
def test_ctrl_c_while_starting_is_one_line(tmp_path, delay):
    """SIGINT at any moment of the start: status 130, exactly one visible line, nothing written.

    Before the package runs any code, the start-up hook ``_0_shadeedit_interrupt.pth``
    (installed by setup.py, editable installs included) handles it; nothing here times how
    long anything takes, only when the signal is sent. (A signal before the interpreter has
    installed any handler, its first 15 ms or so of CPU time, kills it by the default action:
    nothing written, no message, status 130 in a shell. On a machine whose cores are all busy
    that can be 50 ms of wall time, and the first case fails that way.)
    """
    out = tmp_path / "out.png"
    for _ in range(3):  # again only if the signal came before Python ran (see above)
        proc = _popen([_console_script(), "render", "sphere", "--spp", "1024",
                                 "-o", str(out)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, cwd=tmp_path)
        try:
            time.sleep(delay)
            proc.send_signal(signal.SIGINT)
            stdout, stderr = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        if not (proc.returncode == -signal.SIGINT and not stderr and delay < 0.1):
            break
    err = stderr.decode(errors="replace")
    assert "Traceback" not in err and "Fatal Python error" not in err, err
    assert proc.returncode == 130, (proc.returncode, err)
    # What a terminal shows: on a fast machine the render has begun by 0.5 s, and its progress
    # bar, drawn and then erased with carriage returns, is in the raw text but not on screen.
    assert visible_lines(err) == ["shadeedit: interrupted; nothing was written"], err
    assert stdout == b""
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no output, no temporary file


def test_the_start_up_hook_leaves_other_programs_alone():
    """The hook runs in every Python process of the environment: only the command changes."""
    code = "import signal; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"
    r = _run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60)
    assert r.stdout.strip() == "True", r.stderr


def test_main_in_a_process_keeps_its_sigint_handler(tmp_path, capsys):
    """cli.main called from Python (as here) is not the command: Ctrl-C stays the caller's."""
    before = signal.getsignal(signal.SIGINT)
    assert cli.main(["render", str(ROOT / "scenes" / "sphere.xml"), "--spp", "1",
                     "--resolution", "8x8", "-o", str(tmp_path / "out.png")]) == 0
    assert signal.getsignal(signal.SIGINT) is before


# -------------------------------------------------------- render_passes itself
def _scene_and_sensor(size: int = 16):
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 3},
        "sphere": {"type": "sphere", "bsdf": {"type": "diffuse"}},
        "light": {"type": "constant"},
    })
    sensor = mi.load_dict({
        "type": "perspective",
        "to_world": mi.ScalarTransform4f().look_at(origin=[0, -4, 0], target=[0, 0, 0],
                                                   up=[0, 0, 1]),
        "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
    })
    return scene, sensor


class FakeRender:
    """Stands in for mi.render: takes ``per_spp`` seconds per sample, records each pass."""

    def __init__(self, per_spp: float, first_extra: float = 0.0):
        self.per_spp, self.first_extra, self.calls = per_spp, first_extra, []

    def __call__(self, scene, sensor=None, spp=1, seed=0, integrator=None):
        extra = self.first_extra if not self.calls else 0.0
        t0 = time.perf_counter()
        time.sleep(extra + self.per_spp * spp)
        self.calls.append((spp, seed, time.perf_counter() - t0))
        return np.full((2, 2, 3), seed % 5, np.float32)


def test_passes_are_sized_by_work(monkeypatch):
    fake = FakeRender(per_spp=0.0002)
    monkeypatch.setattr(rendering.mi, "render", fake)
    sensor = _scene_and_sensor()[1]
    rendering.render_passes(None, sensor, spp=400, seed=3)
    sizes = [n for n, _, _ in fake.calls]
    pixels = rendering._pixels(sensor)
    assert sum(sizes) == 400 and sizes[0] == 1
    assert all(n * pixels <= rendering.PASS_SAMPLES for n in sizes)
    assert sizes == rendering.pass_sizes(400, pixels)  # the split never depends on timing
    offsets = np.cumsum([0, *sizes[:-1]])
    assert [s for _, s, _ in fake.calls] == [rendering.pass_seed(3, o) for o in offsets]


def test_slow_first_pass_still_shows_the_bar_within_a_second(monkeypatch, capsys):
    fake = FakeRender(per_spp=0.001, first_extra=rendering.BAR_SECONDS + 0.3)
    monkeypatch.setattr(rendering.mi, "render", fake)
    rendering.render_passes(None, _scene_and_sensor()[1], spp=4, progress=True)
    err = capsys.readouterr().err
    assert "4/4" in err


def test_interrupt_erases_the_bar(monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(1)
        time.sleep(0.5)
        return np.zeros((2, 2, 3), np.float32)

    calls: list = []
    monkeypatch.setattr(rendering.mi, "render", interrupted)
    with pytest.raises(KeyboardInterrupt):
        rendering.render_passes(None, _scene_and_sensor()[1], spp=2**16, progress=True)
    assert visible_lines(capsys.readouterr().err) == []


def test_one_spp_is_one_pass_equal_to_mi_render():
    scene, sensor = _scene_and_sensor()
    got = rendering.render_passes(scene, sensor, spp=1, seed=7, progress=True)
    want = np.array(mi.render(scene, sensor=sensor, spp=1, seed=7))
    assert np.array_equal(got, want)


def test_passes_average_to_the_same_image(monkeypatch):
    scene, sensor = _scene_and_sensor()
    real, splits = mi.render, []

    def spy(*args, **kwargs):
        splits[-1].append(kwargs["spp"])
        return real(*args, **kwargs)

    monkeypatch.setattr(rendering.mi, "render", spy)
    images = []
    for _ in range(2):
        splits.append([])
        images.append(rendering.render_passes(scene, sensor, spp=64, seed=1))
    a, b = images
    c = np.array(real(scene, sensor=sensor, spp=256, seed=99))
    assert a.dtype == np.float32 and a.shape == c.shape
    assert np.abs(a - c).mean() < 0.02
    # The same seed and size give the same image bit for bit, however busy the machine.
    assert splits[0] == splits[1] and np.array_equal(a, b)


def test_seeds_stay_within_uint32():
    scene, sensor = _scene_and_sensor(4)
    image = rendering.render_passes(scene, sensor, spp=8, seed=2**32 - 1)
    assert np.isfinite(image).all()
    for offset in (0, 1, 2**20, 2**32 - 1):
        assert 0 <= rendering.pass_seed(2**32 - 1, offset) < 2**32
    seeds = {rendering.pass_seed(5, o) for o in range(10_000)}
    assert len(seeds) == 10_000


@pytest.mark.parametrize("spp, pixels", [
    (1024, 768 * 768),  # 768x768: 1 spp per pass (about 0.5 s of path tracing here)
    (1024, 256 * 256),  # 16 spp per pass
    (7, 16 * 16),  # tiny: the rest in one pass
    (1, 64 * 64),
    (3, 4096 * 4096),  # more pixels than a pass's samples: still 1 spp per pass
])
def test_pass_sizes(spp, pixels):
    sizes = rendering.pass_sizes(spp, pixels)
    assert sum(sizes) == spp and sizes[0] == 1 and all(n >= 1 for n in sizes)
    assert all(n * pixels <= max(rendering.PASS_SAMPLES, pixels) for n in sizes)
    assert all(n & (n - 1) == 0 for n in sizes)  # powers of two (see pass_sizes)
    body = [n for n in sizes[1:] if n == max(sizes[1:])]
    tail = sizes[1 + len(body):]
    assert sizes[1:1 + len(body)] == body  # equal passes of the largest size first
    assert tail == sorted(set(tail), reverse=True)  # then each smaller power once


def test_a_render_in_passes_is_the_same_to_the_last_bit_every_time():
    # 16 spp at 128 x 96 used to render as passes of 1 and 15: the 15 samples of a pixel
    # straddled the threads' blocks, and 3-9 pixels' last bit changed from run to run.
    from conftest import SPHERE_XML

    import mi_shadeedit as se

    s = se.Session(SPHERE_XML, width=128, height=96)
    for spp in (15, 16, 17):
        first = s.render(spp=spp, passes=True)
        for _ in range(3):
            assert np.array_equal(s.render(spp=spp, passes=True), first), spp


def test_a_ctrl_c_that_native_code_swallowed_still_stops_the_command(monkeypatch):
    """Mitsuba runs Python plugins from C++ while it loads a scene: a KeyboardInterrupt the
    command's handler raised in one came back as "failed to instantiate bsdf plugin ...:
    KeyboardInterrupt" (status 2), or was lost and the render ran to its end (status 0;
    both seen in fresh-clone CI runs of test_ctrl_c_while_starting_is_one_line). The handler
    notes that it ran: the load and each render pass raise KeyboardInterrupt after it."""
    from conftest import SPHERE_XML

    import mi_shadeedit as se
    from mi_shadeedit import errors
    from mi_shadeedit.rendering import render_passes

    monkeypatch.setattr(errors, "_interrupted", False)
    s = se.Session(SPHERE_XML, width=8, height=8)
    try:
        errors.sigint_handler(signal.SIGINT, None)
    except KeyboardInterrupt:
        pass  # what the native code did with it
    with pytest.raises(KeyboardInterrupt):
        se.Session(SPHERE_XML, width=8, height=8)
    with pytest.raises(KeyboardInterrupt):
        render_passes(s.scene, s.sensor, spp=4)
    monkeypatch.setattr(errors, "_interrupted", False)
    assert np.isfinite(np.asarray(render_passes(s.scene, s.sensor, spp=4))).all()
