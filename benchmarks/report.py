"""Printing rows, the Markdown table of BENCHMARKS.md, and the JSON result files.

``python -m benchmarks.report [RESULT.json]`` prints the Markdown table of a stored result
(default: the latest).
"""

from __future__ import annotations

import json
import math
import sys
from datetime import datetime
from pathlib import Path
from typing import Any

from .core import Row

RESULTS = Path(__file__).resolve().parent / "results"


def _num(x: float | None) -> str:
    """A value with about 3 significant figures."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    a = abs(x)
    if a >= 100:
        return f"{x:.0f}"
    if a >= 10:
        return f"{x:.1f}"
    if a >= 1:
        return f"{x:.2f}"
    return f"{x:.3f}"


def _ratio(row: Row | dict) -> str:
    r = row["ratio"] if isinstance(row, dict) else row.ratio
    label = row["ratio_label"] if isinstance(row, dict) else row.ratio_label
    if r is None:
        return "—"
    if "share" in label:
        return f"{r:.0%} {label}"
    # Three decimals below 10, so that a ratio just over a target does not print as on it.
    return f"{r:.3f} {label}" if abs(r) < 10 else f"{_num(r)} {label}"


def _met(met: bool | None) -> str:
    return {True: "met", False: "MISSED", None: "—"}[met]


def console_line(row: Row) -> str:
    """One row for the terminal."""
    base = ""
    if row.baseline is not None:
        base = f" | {row.baseline}: {_num(row.baseline_value)} {row.unit} | {_ratio(row)}"
    target = f" | target {row.target}: {_met(row.met)}" if row.target else ""
    compiled = row.info.get("timed_kernels", {}).get("compiled")
    kernels = f" | compiled while timed: {compiled}" if compiled is not None else ""
    return (
        f"  {row.benchmark:17s} {row.case:48s} {_num(row.value):>7s} {row.unit}"
        f" (n={len(row.runs)}){base}{kernels}{target}"
    )


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The results as a Markdown table (one line per row)."""
    out = [
        "| benchmark | case | median | baseline (same run) | ratio | kernels compiled while timed"
        " | target | met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        unit = r["unit"]
        base = "—"
        if r["baseline"] is not None:
            base = f"{r['baseline']}: {_num(r['baseline_value'])} {unit}"
        compiled = r["info"].get("timed_kernels", {}).get("compiled")
        out.append(
            f"| {r['benchmark']} | {r['case']} | {_num(r['value'])} {unit} | {base} |"
            f" {_ratio(r)} | {'—' if compiled is None else compiled} | {r['target'] or '—'} |"
            f" {_met(r['met'])} |"
        )
    return "\n".join(out)


def machine_line(machine: dict[str, Any]) -> str:
    """The machine description in one line."""
    m = machine
    return (
        f"{m['cpu']}, {m['cores']} cores / {m['threads']} threads"
        f"{' (virtualised)' if m.get('virtualised') else ''}, {m.get('simd') or '?'},"
        f" {m.get('memory_gib')} GiB; Dr.Jit {m['drjit']} with {m['drjit_threads']} threads,"
        f" variant {m['variant']}, LLVM {m['llvm']}; Mitsuba {m['mitsuba']}, numpy {m['numpy']},"
        f" Python {m['python']}; {m['os']}; commit {m.get('commit')}"
    )


def write_result(result: dict[str, Any], folder: Path = RESULTS) -> Path:
    """Write ``result`` as ``<folder>/<timestamp>[-smoke].json`` and ``latest[-smoke].json``."""
    folder.mkdir(parents=True, exist_ok=True)
    suffix = "-smoke" if result.get("smoke") else ""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    text = json.dumps(result, indent=2, default=str) + "\n"
    path = folder / f"{stamp}{suffix}.json"
    path.write_text(text)
    (folder / f"latest{suffix}.json").write_text(text)
    return path


def main(argv: list[str]) -> int:
    path = Path(argv[0]) if argv else RESULTS / "latest.json"
    result = json.loads(path.read_text())
    print(f"Machine: {machine_line(result['machine'])}\n")
    print(markdown_table(result["rows"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
