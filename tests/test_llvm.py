"""Finding a libLLVM that drjit can use, and a one-line error when there is none."""

import os
import shutil
import subprocess
import sys

from conftest import ROOT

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


HOOK_CHILD = """
import os, site, sys
sys.path[:0] = {path!r}
sys.prefix = sys.exec_prefix = {prefix!r}  # what site.venv() would have set
before = os.environ.get("DRJIT_LIBLLVM_PATH")
site.addsitedir({hook_dir!r})  # processes mi_shadeedit.pth, as site-packages does at start-up
after = os.environ.get("DRJIT_LIBLLVM_PATH")
import mitsuba as mi  # before mi_shadeedit: what the hook is for
mi.set_variant("llvm_ad_rgb")
import mi_shadeedit as se
image = se.Session({scene!r}, width=8, height=8).render(spp=1)
print(repr(before), repr(after), float(image.max()), bool((image == image).all()))
"""


def test_startup_hook_lets_mitsuba_be_imported_first(tmp_path):
    # The wheel installs mi_shadeedit/mi_shadeedit.pth into site-packages. Run its line in a
    # child started without site (-S), so that no installed copy has run before it.
    shutil.copy(ROOT / "mi_shadeedit" / "mi_shadeedit.pth", tmp_path)
    code = HOOK_CHILD.format(path=[str(ROOT), *sys.path], prefix=sys.prefix,
                             hook_dir=str(tmp_path),
                             scene=str(ROOT / "scenes" / "sphere.xml"))
    env = {k: v for k, v in os.environ.items() if k != "DRJIT_LIBLLVM_PATH"}
    r = subprocess.run([sys.executable, "-S", "-c", code], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    before, after, peak, finite = r.stdout.split()
    assert before == "None" and after == repr(_llvm.find())
    assert float(peak) > 0.2 and finite == "True"


def test_startup_hook_sets_the_path_only_when_free_to(monkeypatch):
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    monkeypatch.delitem(sys.modules, "drjit")  # as at interpreter start
    monkeypatch.setattr(_llvm, "find", lambda: "/opt/llvm/libLLVM.so.19.1")
    _llvm.startup()
    assert os.environ["DRJIT_LIBLLVM_PATH"] == "/opt/llvm/libLLVM.so.19.1"
    monkeypatch.setattr(_llvm, "find", lambda: "/elsewhere/libLLVM.so.18.1")
    _llvm.startup()  # an explicit (here: earlier) choice stays
    assert os.environ["DRJIT_LIBLLVM_PATH"] == "/opt/llvm/libLLVM.so.19.1"


def test_startup_hook_never_raises(monkeypatch):
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    monkeypatch.delitem(sys.modules, "drjit")
    monkeypatch.setattr(_llvm, "find", lambda: 1 / 0)
    _llvm.startup()  # must swallow the error: it runs in every interpreter of the environment
    assert "DRJIT_LIBLLVM_PATH" not in os.environ
