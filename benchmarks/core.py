"""The benchmark registry, the run configuration and the result row."""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass(frozen=True)
class Config:
    """How a run is sized.

    Parameters
    ----------
    smoke
        Tiny sizes and one repeat: proves every benchmark works, in seconds.
    repeats
        Timed runs per measurement (the median is reported).
    warmup
        Untimed runs before timing (compilation, caches).
    """

    smoke: bool = False
    repeats: int = 7
    warmup: int = 1

    def pick(self, full: Any, smoke: Any) -> Any:
        """``smoke`` in smoke mode, else ``full``."""
        return smoke if self.smoke else full


@dataclass
class Row:
    """One measured case of a benchmark, with its baseline from the same run.

    Parameters
    ----------
    benchmark, case
        Which benchmark and which case of it (e.g. ``"V=1e6 K=64"``).
    unit
        Unit of ``value``, ``runs`` and the baseline (``"ms"``, ``"s"``, ``"MiB"``).
    value, runs
        Median and all timed runs of the measured thing.
    baseline, baseline_value, baseline_runs
        What it is compared with, its median and runs (None where there is no baseline).
    ratio, ratio_label
        The comparison, and what it means (e.g. ``"speed-up vs numpy"``).
    target, met
        The target in words, and whether it is met (None where there is none).
    info
        Anything else worth recording (kernel compilations, sizes, breakdowns).
    """

    benchmark: str
    case: str
    unit: str
    value: float
    runs: list[float]
    baseline: str | None = None
    baseline_value: float | None = None
    baseline_runs: list[float] = field(default_factory=list)
    ratio: float | None = None
    ratio_label: str = ""
    target: str = ""
    met: bool | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


BenchFn = Callable[[Config], Iterable[Row]]


@dataclass(frozen=True)
class Benchmark:
    """A registered benchmark: a function of the :class:`Config` yielding rows."""

    name: str
    fn: BenchFn
    order: int
    description: str


REGISTRY: dict[str, Benchmark] = {}


def benchmark(name: str, order: int = 100) -> Callable[[BenchFn], BenchFn]:
    """Register ``fn`` as the benchmark ``name``; ``order`` sorts the suite.

    Examples
    --------
    >>> @benchmark("my feature", order=60)
    ... def run(cfg: Config):
    ...     yield Row("my feature", "case", "ms", 1.0, [1.0])
    """

    def wrap(fn: BenchFn) -> BenchFn:
        if name in REGISTRY and REGISTRY[name].fn is not fn:
            raise ValueError(f"benchmark {name!r} is registered twice")
        doc = (fn.__doc__ or "").strip().splitlines()
        REGISTRY[name] = Benchmark(name, fn, order, doc[0] if doc else "")
        return fn

    return wrap


def discover() -> list[Benchmark]:
    """Import every ``benchmarks.bench_*`` module and return the registry in suite order."""
    import benchmarks

    for mod in pkgutil.iter_modules(benchmarks.__path__):
        if mod.name.startswith("bench_"):
            importlib.import_module(f"benchmarks.{mod.name}")
    return sorted(REGISTRY.values(), key=lambda b: (b.order, b.name))
