"""Finding a libLLVM that drjit can use, and a one-line error when there is none."""

import os
import subprocess
import sys

from mi_shadeedit import _llvm


def _touch(folder, *names):
    for name in names:
        (folder / name).write_bytes(b"\x7fELF")


def test_version_from_file_names():
    assert _llvm._major("libLLVM-15.so.1") == 15
    assert _llvm._major("libLLVM-19.so") == 19
    assert _llvm._major("libLLVM.so.19.1") == 19
    assert _llvm._major("libLLVM-14.0.6.so.1") == 14
    assert _llvm._major("libLTO.so.19.1") is None


def test_only_llvm_14_and_15_is_not_enough(tmp_path):
    _touch(tmp_path, "libLLVM-14.so.1", "libLLVM-15.so.1")
    assert [m for m, _ in _llvm.candidates([str(tmp_path)])] == [15, 14]
    assert _llvm.find([str(tmp_path)]) is None


def test_newest_usable_llvm_wins(tmp_path):
    _touch(tmp_path, "libLLVM-15.so.1", "libLLVM.so.19.1", "libLLVM-17.so")
    assert _llvm.find([str(tmp_path)]) == str(tmp_path / "libLLVM.so.19.1")


def test_this_environment_provides_one():
    # `pip install .` brings karellen-llvm-core (or the system has a new enough one).
    assert _llvm.find() is not None


def _doctor(env):
    env = {k: v for k, v in {**os.environ, **env}.items() if v is not None}
    return subprocess.run([sys.executable, "-m", "mi_shadeedit.cli", "doctor"], env=env,
                          capture_output=True, text=True, timeout=120)


def test_no_usable_llvm_gives_one_line_error_not_an_abort(tmp_path):
    _touch(tmp_path, "libLLVM-15.so.1")
    env = {"MI_SHADEEDIT_LLVM_DIRS": str(tmp_path), "DRJIT_LIBLLVM_PATH": None}
    r = _doctor(env)
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("shadeedit: error: no libLLVM >= 16 found")
    assert "karellen-llvm-core" in last


def test_bad_explicit_path_is_reported(tmp_path):
    r = _doctor({"DRJIT_LIBLLVM_PATH": str(tmp_path / "nope.so")})
    assert r.returncode == 2
    assert "DRJIT_LIBLLVM_PATH" in r.stderr.strip().splitlines()[-1]
