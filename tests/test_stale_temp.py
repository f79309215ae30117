"""Temporary files a killed writer left are removed by later writes (issue 13, task 3).

``kill -9`` (or a power cut) during a write leaves the hidden ``.shadeedit-*`` file that
:func:`~mi_shadeedit.fileio.atomic_output` writes through. Its name carries the writer's host
and pid, and the next write into the same folder removes it once that process is gone; the
temporary file of a writer still at work is kept.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import mi_shadeedit as se
from mi_shadeedit import fileio

#: Writes half a file through atomic_output, says where, and waits to be killed.
_WRITER = """
import sys, time
from mi_shadeedit import fileio
with fileio.atomic_output(sys.argv[1]) as tmp:
    with open(tmp, "wb") as f:
        f.write(b"partial")
    print(tmp, flush=True)
    time.sleep(120)
"""


def _writer(out: Path) -> tuple[subprocess.Popen, Path]:
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(out)], stdout=subprocess.PIPE,
                            text=True)
    tmp = Path(proc.stdout.readline().strip())
    assert tmp.parent == out.parent and tmp.name.startswith(fileio.TEMP_PREFIX), tmp
    assert tmp.read_bytes() == b"partial"
    return proc, tmp


def _age(path: Path, seconds: float) -> None:
    then = time.time() - seconds
    os.utime(path, (then, then))


def test_a_killed_writers_file_goes_with_the_next_write(tmp_path):
    killed, stale = _writer(tmp_path / "render.png")
    killed.send_signal(signal.SIGKILL)  # no finally block runs: the file stays
    killed.wait(timeout=30)
    assert stale.exists()
    live, kept = _writer(tmp_path / "other.png")
    try:
        se.Edits().save(tmp_path / "edits.json")  # any later write into the same folder
        assert not stale.exists()
        assert kept.exists()  # its writer is still at work
        fileio.write_image(tmp_path / "image.png", np.zeros((2, 2, 3), np.float32))
        assert kept.exists()
    finally:
        live.kill()
        live.wait(timeout=30)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["edits.json", "image.png", kept.name])
    fileio.write_image(tmp_path / "image.png", np.ones((2, 2, 3), np.float32))
    assert not kept.exists()  # killed too by now


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_which_files_are_stale(tmp_path):
    host = fileio._host_tag()  # noqa: SLF001
    dead, mine = _dead_pid(), os.getpid()
    files = {
        f".shadeedit-{host}-{dead}-abcd1234.png": True,  # its writer is gone
        f".shadeedit-{host}-{dead}-abcd1234": True,  # no suffix (an output without one)
        f".shadeedit-{host}-{mine}-abcd1234.exr": False,  # a live writer (this process)
        f".shadeedit-0badc0de-{dead}-abcd1234.png": False,  # another host: its pid means
        ".shadeedit-abcd1234.png": False,  # an older version's: no pid, young
        ".shadeedit-notes.txt": False,  # not a name this tool makes
        "render.png": False,
    }
    old = {  # older than STALE_SECONDS: stale whoever wrote them (a pid may be reused)
        f".shadeedit-{host}-{mine}-old12345.png": True,
        f".shadeedit-0badc0de-{dead}-old12345.png": True,
        ".shadeedit-old12345.json": True,
        ".shadeedit-old12345.txt": False,  # an older version never wrote .txt files
    }
    for name in files:
        (tmp_path / name).write_bytes(b"x")
    for name in old:
        (tmp_path / name).write_bytes(b"x")
        _age(tmp_path / name, fileio.STALE_SECONDS + 60)
    (tmp_path / f".shadeedit-{host}-{dead}-dir12345.png").mkdir()  # folders are left alone
    removed = fileio.remove_stale_temp_files(tmp_path)
    expected = {n for n, stale in {**files, **old}.items() if stale}
    assert set(removed) == expected
    assert {p.name for p in tmp_path.iterdir()} == (
        set(files) | set(old) | {f".shadeedit-{host}-{dead}-dir12345.png"}) - expected


def test_temp_names_carry_the_host_and_pid(tmp_path):
    with fileio.atomic_output(tmp_path / "x.PNG") as tmp:
        name = Path(tmp).name
        assert name.startswith(fileio.temp_prefix()) and name.endswith(".png")
        assert fileio.remove_stale_temp_files(tmp_path) == []  # ours, alive
        Path(tmp).write_bytes(b"done")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.PNG"]


def test_an_unreadable_folder_is_no_error(tmp_path):
    assert fileio.remove_stale_temp_files(tmp_path / "missing") == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root removes files from read-only folders")
def test_what_cannot_be_removed_is_left(tmp_path):
    stale = tmp_path / f".shadeedit-{fileio._host_tag()}-{_dead_pid()}-abcd1234.png"  # noqa: SLF001
    stale.write_bytes(b"x")
    tmp_path.chmod(0o555)
    try:
        assert fileio.remove_stale_temp_files(tmp_path) == []
    finally:
        tmp_path.chmod(0o755)
    assert stale.exists()
