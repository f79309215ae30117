"""Handing the freed heap back to the system after an edit comes to rest.

A drag at 1e6 vertices makes and frees arrays of tens of megabytes. glibc's malloc keeps many
of them in its heap (its threshold for giving big blocks their own mapping rises with the
sizes it has seen), so the process's resident size grows by what was free: 90 MB after 16
drags on a 1e6-vertex sphere, and every later drag's peak stands on it. ``malloc_trim``
returns those pages; it runs when an edit rests (an exact apply), never while a drag moves.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

_trim = None


def _load():
    global _trim
    if _trim is None:
        _trim = False
        if sys.platform.startswith("linux"):
            try:
                libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
                _trim = libc.malloc_trim  # glibc only (musl has none)
                _trim.argtypes, _trim.restype = [ctypes.c_size_t], ctypes.c_int
            except (OSError, AttributeError):
                _trim = False
    return _trim


def release_free_memory() -> bool:
    """Return the heap's free pages to the system (glibc); False where there is no way."""
    trim = _load()
    if not trim:
        return False
    trim(0)
    return True
