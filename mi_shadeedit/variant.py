"""Choosing the Mitsuba variant, and a check that the CPU backend will not abort."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from . import _llvm
from .errors import ShadeEditError

DEFAULT_VARIANT = "llvm_ad_rgb"


def set_variant(name: str | None = None) -> str:
    """Activate ``name`` (default: the active variant, else ``llvm_ad_rgb``).

    Raises
    ------
    ShadeEditError
        For an unknown variant, or an LLVM too old for Dr.Jit (which would abort the process).
    """
    name = name or mi.variant() or DEFAULT_VARIANT
    if name not in mi.variants():
        raise ShadeEditError(
            f"unknown Mitsuba variant {name!r}; available: {', '.join(mi.variants())}"
        )
    if not name.startswith(("llvm_", "cuda_")) or "rgb" not in name:
        raise ShadeEditError(f"variant {name!r} is not supported; use llvm_ad_rgb or cuda_ad_rgb")
    if name.startswith("llvm_"):
        check_llvm()
    if name.startswith("cuda_") and not dr.has_backend(dr.JitBackend.CUDA):
        raise ShadeEditError(f"variant {name} needs a CUDA GPU and driver; none was found")
    if mi.variant() != name:
        mi.set_variant(name)
    return name


def ensure_variant() -> str:
    """The active variant, activating the default one if none is."""
    return mi.variant() or set_variant()


def check_llvm() -> tuple[int, int, int]:
    """The LLVM version Dr.Jit uses; raises if it is missing or one that aborts the process."""
    if _llvm.error is not None:
        raise _llvm.error
    if not dr.has_backend(dr.JitBackend.LLVM):
        raise ShadeEditError(
            "Dr.Jit's CPU backend found no usable libLLVM; " + _llvm._FIX  # noqa: SLF001
        )
    version = tuple(dr.detail.llvm_version())
    if version[0] < _llvm.MIN_LLVM_MAJOR:
        raise ShadeEditError(
            f"Dr.Jit loaded LLVM {'.'.join(map(str, version))}, which aborts the process; "
            "import mi_shadeedit before drjit/mitsuba (`pip install .` adds a start-up hook"
            " that does it; editable installs lack it), or " + _llvm._FIX  # noqa: SLF001
        )
    return version
