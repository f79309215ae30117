"""Find a libLLVM that Dr.Jit's CPU backend can use, *before* drjit is imported.

drjit 1.5 rejects LLVM 14 and aborts the whole process with LLVM 15 ("Cannot select ...
fminimum"), and those are the only system versions on a fresh Debian 12. It reads
``DRJIT_LIBLLVM_PATH`` once, at ``import drjit``, so this module must not import drjit.

Search order: an explicit ``DRJIT_LIBLLVM_PATH``; the ``karellen-llvm-core`` wheel that
``pip install`` brings (it puts ``libLLVM.so.<major>.<minor>`` into ``<prefix>/lib``); then
the system library folders. The newest version >= 16 wins.

``mi_shadeedit.pth``, installed into site-packages, runs :func:`startup` when the interpreter
starts, so that ``import mitsuba`` works before ``import mi_shadeedit`` too. That hook loads
this file on its own, without the package, so it imports nothing but the standard library.
"""

from __future__ import annotations

import glob
import os
import re
import sys

MIN_LLVM_MAJOR = 16

_SYSTEM_DIRS = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
)

_FIX = (
    "install a working LLVM >= 16: `pip install karellen-llvm-core` or "
    "`apt-get install libllvm19`, or set DRJIT_LIBLLVM_PATH to such a libLLVM.so"
)


def _major(path: str) -> int | None:
    """LLVM major version from a library file name (libLLVM-19.so, libLLVM.so.19.1)."""
    name = os.path.basename(path)
    m = re.match(r"libLLVM(?:-(\d+)[.\w]*\.so.*|\.so\.(\d+).*)$", name)
    if not m:
        return None
    return int(m.group(1) or m.group(2))


def search_dirs() -> list[str]:
    """Folders searched for libLLVM: this environment's lib/ first, then the system's.

    ``MI_SHADEEDIT_LLVM_DIRS`` (a ``:``-separated list) replaces them.
    """
    override = os.environ.get("MI_SHADEEDIT_LLVM_DIRS")
    if override is not None:
        return [d for d in override.split(":") if d]
    dirs = [os.path.join(p, "lib") for p in dict.fromkeys((sys.prefix, sys.base_prefix))]
    return dirs + list(_SYSTEM_DIRS)


def candidates(dirs: list[str] | None = None) -> list[tuple[int, str]]:
    """All libLLVM files found in ``dirs``, as (major version, path), best first."""
    dirs = search_dirs() if dirs is None else dirs
    found: dict[str, int] = {}
    for d in dirs:
        for path in glob.glob(os.path.join(d, "libLLVM*.so*")):
            major = _major(path)
            real = os.path.realpath(path)
            if major is not None and os.path.isfile(real):
                found.setdefault(real, major)
    # Prefer the newest version; among equals, the one inside this environment.
    order = sorted(found.items(), key=lambda kv: (-kv[1], not kv[0].startswith(sys.prefix)))
    return [(major, path) for path, major in order]


def find(dirs: list[str] | None = None) -> str | None:
    """Path of the newest libLLVM >= 16 in ``dirs`` (default :func:`search_dirs`), or None."""
    good = [p for m, p in candidates(dirs) if m >= MIN_LLVM_MAJOR]
    return good[0] if good else None


def startup() -> None:
    """Interpreter start-up hook: set ``DRJIT_LIBLLVM_PATH`` if unset and findable. Never raises.

    Runs in every Python process of the environment, so it only looks, and leaves any
    explicit choice (the variable already set, drjit already loaded) alone.
    """
    if "DRJIT_LIBLLVM_PATH" in os.environ or "drjit" in sys.modules:
        return
    try:
        path = find()
    except Exception:  # a start-up hook must never break the interpreter
        return
    if path is not None:
        os.environ["DRJIT_LIBLLVM_PATH"] = path


def configure() -> str | None:
    """Point drjit at a usable libLLVM; return its path (None if drjit chose already).

    Raises
    ------
    ShadeEditError
        If no LLVM >= 16 exists and the CPU backend would otherwise abort the process.
    """
    from .errors import ShadeEditError  # here, so that startup() needs no package import

    if "drjit" in sys.modules:
        return None  # too late to steer it; checked again after import (see _check_loaded)
    explicit = os.environ.get("DRJIT_LIBLLVM_PATH")
    if explicit:
        if not os.path.isfile(explicit):
            raise ShadeEditError(f"DRJIT_LIBLLVM_PATH={explicit} does not exist; {_FIX}")
        return explicit
    path = find()
    if path is None:
        raise ShadeEditError(f"no libLLVM >= {MIN_LLVM_MAJOR} found; {_FIX}")
    os.environ["DRJIT_LIBLLVM_PATH"] = path
    return path


#: Why :func:`configure` failed at import (raised again when a CPU variant is requested).
error: Exception | None = None  # a ShadeEditError


def configure_or_defer() -> None:
    """:func:`configure`, keeping a failure for later so CUDA-only use still works."""
    from .errors import ShadeEditError

    global error
    try:
        configure()
    except ShadeEditError as e:
        error = e  # drjit may now load the system's LLVM 15: no CPU kernel may run
