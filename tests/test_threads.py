"""A Session leaves numpy's BLAS one thread (mi_shadeedit.threads), unless told otherwise."""

import os
import subprocess
import sys

import pytest

PROBE = """
import threadpoolctl, numpy
before = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
import mi_shadeedit as se
try:
    se.Session("sphere", width=8, height=8)
except se.ShadeEditError as e:
    print("error:", e)
after = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
print(before, after)
"""


def _probe(value):
    env = {k: v for k, v in os.environ.items() if k != "MI_SHADEEDIT_BLAS_THREADS"}
    env["OPENBLAS_NUM_THREADS"] = "2"  # as numpy starts on a 2-core machine
    if value is not None:
        env["MI_SHADEEDIT_BLAS_THREADS"] = value
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()


@pytest.mark.parametrize("value, want", [(None, 1), ("2", 2), ("keep", 2)])
def test_a_session_sets_numpys_blas_threads(value, want):
    lines = _probe(value)
    before, after = lines[-1].split("] [")
    assert before.strip("[]").split(", ") == ["2"], lines  # the probe starts with two
    assert after.strip("[]").split(", ") == [str(want)], lines


def test_a_bad_count_is_one_line():
    lines = _probe("many")
    assert lines[0].startswith("error: MI_SHADEEDIT_BLAS_THREADS must be a thread count"), lines
