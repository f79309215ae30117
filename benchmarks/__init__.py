"""Benchmark suite of mi_shadeedit: ``python -m benchmarks [--smoke]``.

Each benchmark lives in its own ``bench_*.py`` module and registers itself with
:func:`benchmarks.core.benchmark`; it yields :class:`benchmarks.core.Row` objects, each a median
over several runs next to a baseline measured in the same run. New capabilities add a module
(and rows) without touching the runner. Benchmarks never fail on a time: a missed target is
reported, not raised.
"""

# Importing the package first points Dr.Jit at a working libLLVM; it must come before anything
# in this suite imports drjit or mitsuba.
import mi_shadeedit  # noqa: F401
