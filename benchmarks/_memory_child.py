"""Child process of the memory benchmark: load a scene, optionally edit it, render, report.

``python -m benchmarks._memory_child SCENE.xml DRAGS SIZE`` prints one JSON object with the
peak (and current) resident set size of this process at each stage: after the imports, after
loading the scene, after the drags, after the render. ``DRAGS`` -1: Mitsuba alone loads and
renders the scene (a twin of it with Mitsuba's ``diffuse``: the floor any plugin stands
on). A process of its own per measurement is the only way to get a peak that earlier work
in the same process does not mask.

The peak is ``VmHWM`` of /proc/self/status (Linux), the high-water mark of this process image.
``ru_maxrss`` is reported too but is not used: Linux carries the forking parent's high-water
mark across ``exec`` into it, so a child of a big benchmark runner reports the runner's peak
(a child of a 400 MiB parent says 407 MiB where VmHWM says 11 MiB).
"""

from __future__ import annotations

import json
import resource
import sys
import time


def maxrss_mib() -> float:
    """``ru_maxrss`` in MiB (KiB on Linux); includes the parent's peak before ``exec``."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _status_mib(field: str) -> float | None:
    """A memory field of /proc/self/status in MiB (None where there is none)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def peak_mib() -> float:
    """Peak resident set size of this process image so far: VmHWM, else ``ru_maxrss``."""
    peak = _status_mib("VmHWM")
    return maxrss_mib() if peak is None else peak


def stage(peaks: dict, current: dict, name: str) -> None:
    peaks[name] = peak_mib()
    current[name] = _status_mib("VmRSS")


def plain(scene: str, size: int) -> None:
    """Mitsuba alone (no Session, no shadeedit plugin): load ``scene`` and render it once.

    (Run as ``python -m benchmarks._memory_child``, the package has imported first and
    pointed Dr.Jit at a working libLLVM.)
    """
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    peak: dict[str, float] = {}
    rss: dict[str, float | None] = {}
    stage(peak, rss, "imports")
    start = time.perf_counter()
    loaded_scene = mi.load_file(scene, width=size, height=size)
    loaded = time.perf_counter()
    stage(peak, rss, "loaded")
    dr.eval(mi.render(loaded_scene, spp=1))
    done = time.perf_counter()
    stage(peak, rss, "rendered")
    print(json.dumps({
        "drags": 0, "peak_mib": peak_mib(), "ru_maxrss_mib": maxrss_mib(),
        "peak_mib_after": peak, "rss_mib_after": rss,
        "load_s": loaded - start, "edit_s": 0.0, "render_s": done - loaded,
    }))


def main(argv: list[str]) -> None:
    scene, drags, size = argv[0], int(argv[1]), int(argv[2])
    if drags < 0:
        plain(scene, size)
        return
    import benchmarks  # noqa: F401  (steers drjit to a working libLLVM first)
    from mi_shadeedit import Session, register

    from .workload import random_drags

    register()
    peak: dict[str, float] = {}
    rss: dict[str, float | None] = {}
    stage(peak, rss, "imports")
    start = time.perf_counter()
    session = Session(scene, width=size, height=size)
    loaded = time.perf_counter()
    stage(peak, rss, "loaded")
    surface = session.editable().surface if drags else None
    for g in random_drags(drags, seed=7):
        # On the unit sphere; projected onto the mesh (a lumpy one is not the unit sphere).
        a, b = surface.project_np([g.source, g.target])
        session.drag(a, b, kernel=g.kernel, radius=g.radius)
    edited = time.perf_counter()
    stage(peak, rss, "edited")
    session.render(spp=1)
    done = time.perf_counter()
    stage(peak, rss, "rendered")
    print(json.dumps({
        "vertices": len(session.editable().rest),
        "drags": len(session.edits),
        "peak_mib": peak_mib(),
        "ru_maxrss_mib": maxrss_mib(),
        "peak_mib_after": peak,
        "rss_mib_after": rss,
        "load_s": loaded - start,
        "edit_s": edited - loaded,
        "render_s": done - edited,
    }))


if __name__ == "__main__":
    main(sys.argv[1:])
