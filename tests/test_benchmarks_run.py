"""The benchmark runner (``python -m benchmarks``): a benchmark that needs a pip extra this
environment lacks is skipped with one line, not reported as failed with a traceback, and the
rows it made before are kept (a fresh-eyes run: ``pip install .`` then ``--smoke`` ended
with "3 benchmark(s) failed")."""

from __future__ import annotations

import json

import benchmarks.__main__ as runner
from benchmarks.core import Benchmark, Row
from mi_shadeedit.errors import MissingExtra


def _row(case: str) -> Row:
    return Row(benchmark="fake", case=case, unit="ms", value=1.0, runs=[1.0])


def test_a_benchmark_needing_a_missing_extra_is_skipped_not_failed(monkeypatch, capsys,
                                                                   tmp_path):
    def needs_editor(cfg):
        yield _row("without the editor")
        raise MissingExtra("the Jupyter editor needs anywidget and JupyterLab: pip install"
                           " '.[editor]'")

    def broken(cfg):
        raise RuntimeError("a real failure")
        yield

    monkeypatch.setattr(runner, "discover", lambda: [
        Benchmark("needs editor", needs_editor, 1, "a part needs the editor"),
        Benchmark("broken", broken, 2, "fails")])
    monkeypatch.setattr(runner, "RESULTS", tmp_path)
    assert runner.main(["--smoke", "--only", "needs editor"]) == 0
    out = capsys.readouterr()
    assert "needs editor: skipped the rest, the Jupyter editor needs" in out.out
    assert "0 benchmark(s) failed, 1 skipped" in out.out and "Traceback" not in out.err
    result = json.loads((tmp_path / "latest-smoke.json").read_text())
    assert [r["case"] for r in result["rows"]] == ["without the editor"]
    assert result["skipped"][0]["benchmark"] == "needs editor"
    # Any other exception is still a failure.
    assert runner.main(["--smoke", "--only", "broken"]) == 1
    assert "broken FAILED" in capsys.readouterr().err
