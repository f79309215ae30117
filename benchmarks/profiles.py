"""Where the time goes: ablations behind the analysis in BENCHMARKS.md (not part of the suite).

``python -m benchmarks.profiles [frame|edits ...]`` measures, in one process and
interleaved, the current code against variants of it:

- ``frame``: the shadeedit BSDF with parts of its shading normal removed, against ``diffuse``
  (kernel execution time from Dr.Jit's kernel history, and wall time).
- ``edits``: ``Edits.lookup_dr`` (a loop that skips a drag for packets of points outside its
  support, ``dr.if_stmt``) against the same loop without skipping, and against the drags
  unrolled with their values as opaque scalars, on mesh-ordered and on shuffled points.

The variants are prototypes for proposed core changes; they monkeypatch nothing permanently.
"""

from __future__ import annotations

import math
import sys
import tempfile
from collections.abc import Callable

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_shadeedit import Edits, Session, Sphere, register
from mi_shadeedit import bsdf as plugin
from mi_shadeedit import edits as edits_mod

from .scenes import SPHERE_XML, diffuse_twin
from .timing import KernelLog, interleaved, median, sync
from .workload import random_drags, sphere_points


def _table(title: str, results: dict[str, tuple[float, ...]], header: tuple[str, ...]) -> None:
    print(f"\n{title}")
    print("  " + "".join(f"{h:>14s}" for h in ("variant".ljust(30), *header)))
    for name, values in results.items():
        print(f"  {name:30s}" + "".join(f"{v:14.2f}" for v in values))


# ---------------------------------------------------------------------------- frame
def _normal_own(self, si, active):
    return mi.Vector3f(0, 0, 1)


def _normal_attribute_only(self, si, active):
    has = si.shape.has_attribute(plugin.LOOKUP_ATTRIBUTE, active)
    lookup = mi.Vector3f(si.shape.eval_attribute_3(plugin.LOOKUP_ATTRIBUTE, si, active & has))
    n = dr.normalize(self.normal_to_world @ lookup)
    return dr.select(has, si.to_local(n), mi.Vector3f(0, 0, 1))


def _normal_analytic(self, si, active):
    has = si.shape.has_attribute(plugin.LOOKUP_ATTRIBUTE, active)
    lookup = mi.Point3f(si.shape.eval_attribute_3(plugin.LOOKUP_ATTRIBUTE, si, active & has))
    n_obj = self.surface.normal_from_uv(self.surface.to_uv(lookup))
    n = dr.normalize(self.normal_to_world @ n_obj)
    return dr.select(has, si.to_local(n), mi.Vector3f(0, 0, 1))


def profile_frame(size: int = 1024, spp: int = 4, repeats: int = 7) -> None:
    """Kernel and wall ms per frame of shading-normal variants of the plugin, and diffuse."""
    cls = plugin.bsdf_class()
    full = cls.shading_normal
    variants: dict[str, Callable | None] = {
        "diffuse (baseline)": None,
        "shadeedit (as is)": full,
        "own normal (no lookup)": _normal_own,
        "lookup attribute only": _normal_attribute_only,
        "lookup, analytic normal": _normal_analytic,
    }
    session = Session(SPHERE_XML, width=size, height=size)
    with tempfile.TemporaryDirectory() as tmp:
        base = mi.load_file(str(diffuse_twin(tmp)), width=str(size), height=str(size))
    kernel_ms: dict[str, list[float]] = {k: [] for k in variants}

    def runner(name: str, fn: Callable | None) -> Callable[[int], None]:
        def run(i: int) -> None:
            cls.shading_normal = fn or full
            with KernelLog() as log:
                sync(mi.render(base if fn is None else session.scene, spp=spp))
            if i >= 0:
                kernel_ms[name].append(sum(e["execution_time"] for e in log.entries))

        return run

    try:
        walls = interleaved([runner(k, f) for k, f in variants.items()], repeats, warmup=1)
    finally:
        cls.shading_normal = full
    ref = median(kernel_ms["diffuse (baseline)"])
    _table(
        f"frame {size}x{size} {spp} spp, medians of {repeats}",
        {
            k: (median(w), median(kernel_ms[k]), median(kernel_ms[k]) / ref)
            for k, w in zip(variants, walls, strict=True)
        },
        ("wall ms", "kernel ms", "x diffuse"),
    )


# ---------------------------------------------------------------------------- edits
def _lookup_without_skipping(edits: Edits, x: mi.Point3f, surface) -> mi.Point3f:
    """The loop before packet skipping: every drag does the full work for every point."""
    buf = mi.Float(edits_mod.pack(edits.drags))
    count = dr.opaque(mi.UInt32, len(edits.drags))

    def body(k, p):
        k = k - 1
        b, _ = edits_mod._gather_target(buf, k)  # noqa: SLF001
        a, r, kid = edits_mod._gather_source(buf, k)  # noqa: SLF001
        return k, edits_mod.warp(p, a, b, r, kid, surface)

    _, p = dr.while_loop(state=(mi.UInt32(count), mi.Point3f(x)), cond=lambda k, p: k > 0,
                         body=body)
    return p


def _lookup_unrolled(edits: Edits, x: mi.Point3f, surface) -> mi.Point3f:
    """One traced block per drag, its values as opaque scalars (no per-lane gathers).

    Compiles once per drag *count* (not per value), and traces K blocks in Python per call.
    """
    p = mi.Point3f(x)
    for g in reversed(edits.drags):
        a = dr.opaque(mi.Point3f, g.source)
        b, r = dr.opaque(mi.Point3f, g.target), dr.opaque(mi.Float, g.radius)
        reach2 = dr.opaque(mi.Float, g.radius**2 * (1 + 1e-5) if g.kernel == "wendland"
                           else math.inf)
        kid = dr.opaque(mi.UInt32, edits_mod.KERNELS.index(g.kernel))
        p = edits_mod._warp_where_supported(  # noqa: SLF001
            p, b, reach2, lambda a=a, r=r, kid=kid: (a, r, kid), surface)
    return p


def profile_edits(vertices: int = 1_000_000, drags: int = 64, repeats: int = 7) -> None:
    """``lookup_dr`` against its predecessor and an unrolled prototype, in two point orders."""
    surface = Sphere()
    sets = [Edits(random_drags(drags, seed=i)) for i in range(repeats + 1)]
    variants = {
        "lookup_dr (as is)": lambda e, x: e.lookup_dr(x, surface),
        "loop without skipping": lambda e, x: _lookup_without_skipping(e, x, surface),
        "unrolled, opaque values": lambda e, x: _lookup_unrolled(e, x, surface),
    }
    results = {}
    for order in ("mesh order", "shuffled"):
        pts = sphere_points(vertices)
        if order == "shuffled":
            pts = pts[:, np.random.default_rng(0).permutation(vertices)]
        x = mi.Point3f(*pts)
        sync(x)
        ref = np.array(sets[0].lookup_dr(x, surface))
        exact = {k: bool(np.array_equal(ref, np.array(f(sets[0], x)))) for k, f in variants.items()}
        with KernelLog() as log:
            runs = interleaved(
                [lambda i, f=f, x=x: sync(f(sets[i + 1], x)) for f in variants.values()],
                repeats,
                warmup=0,
            )
        base = median(runs[0])
        for (name, _), t in zip(variants.items(), runs, strict=True):
            results[f"{name} ({order}, exact={exact[name]})"] = (median(t), base / median(t))
        print(f"  {order}: kernels compiled while timed: {log.compiled}")
    _table(f"edits V={vertices} K={drags}, medians of {repeats}", results, ("ms", "speed-up"))


PROFILES = {"frame": profile_frame, "edits": profile_edits}


def main(argv: list[str]) -> int:
    register()
    for name in argv or list(PROFILES):
        PROFILES[name]()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
