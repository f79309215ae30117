"""Frame: ms per ``direct`` render of the paper's sphere, shadeedit vs Mitsuba's ``diffuse``."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator

import mitsuba as mi

from mi_shadeedit import Session, register

from .core import Config, Row, benchmark
from .scenes import FIG1_EDITS, SPHERE_XML, diffuse_twin
from .timing import KernelLog, interleaved, median, sync

NAME = "frame"
TARGET_RATIO = 1.10


def render(scene: mi.Scene, spp: int, seed: int = 0) -> mi.TensorXf:
    """One frame, really computed (evaluated and synchronised)."""
    image = mi.render(scene, spp=spp, seed=seed)
    sync(image)
    return image


@benchmark(NAME, order=20)
def run(cfg: Config) -> Iterator[Row]:
    """ms per frame at 256^2 and 1024^2, 1 and 16 spp; baseline: the same scene with diffuse."""
    register()
    sizes = cfg.pick([256, 1024], [32])
    spps = cfg.pick([1, 16], [1])
    with tempfile.TemporaryDirectory(prefix="shadeedit-bench-") as tmp:
        twin = diffuse_twin(tmp)
        for size in sizes:
            session = Session(SPHERE_XML, width=size, height=size)
            session.load_edits(FIG1_EDITS)  # edited, as in the demo (cost does not depend on it)
            baseline = mi.load_file(str(twin), width=str(size), height=str(size))
            for spp in spps:
                with KernelLog() as warm:
                    render(session.scene, spp)
                    render(baseline, spp)
                with KernelLog() as timed:
                    edited, diffuse = interleaved(
                        [
                            lambda i, spp=spp, s=session.scene: render(s, spp),
                            lambda i, spp=spp, s=baseline: render(s, spp),
                        ],
                        cfg.repeats,
                        warmup=max(cfg.warmup - 1, 0),
                    )
                t, t_ref = median(edited), median(diffuse)
                yield Row(
                    NAME,
                    f"{size}x{size} {spp} spp",
                    "ms",
                    t,
                    edited,
                    baseline="diffuse",
                    baseline_value=t_ref,
                    baseline_runs=diffuse,
                    ratio=t / t_ref,
                    ratio_label="x diffuse",
                    target=f"<= {TARGET_RATIO:.2f}x diffuse",
                    met=t / t_ref <= TARGET_RATIO,
                    info={
                        "integrator": "direct (emitter_samples=1, bsdf_samples=0)",
                        "ns_per_sample": t * 1e6 / (size * size * spp),
                        "warmup_kernels": warm.summary(),
                        "timed_kernels": timed.summary(),
                    },
                )
