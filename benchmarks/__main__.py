"""``python -m benchmarks``: run the suite, print medians and ratios, write a JSON result.

Options: ``--smoke`` (tiny sizes, one repeat: proves the suite works), ``--repeats N``,
``--only NAME`` (repeatable; a substring of a benchmark name), ``--list``, ``--variant``,
``--markdown`` (print the Markdown table at the end). The exit status is 1 only if a
benchmark raised; a missed target never fails the run, and a benchmark needing an extra
this environment lacks (the editor's, the farm's) says so in one line and is skipped. A
smoke run judges no target (its sizes are not the targets'): ``met`` is left empty and
recorded as ``info["met_at_smoke_size"]``.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from datetime import datetime, timezone

import mi_shadeedit
from mi_shadeedit.errors import MissingExtra

from .core import Config, discover
from .machine import describe
from .report import RESULTS, console_line, machine_line, markdown_table, write_result


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help="tiny sizes, 1 repeat (CI)")
    p.add_argument("--repeats", type=int, help="timed runs per measurement (default 7; smoke 1)")
    p.add_argument("--only", action="append", metavar="NAME", help="run matching benchmarks")
    p.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    p.add_argument("--variant", help="Mitsuba variant (default llvm_ad_rgb)")
    p.add_argument("--markdown", action="store_true", help="print the Markdown table at the end")
    p.add_argument("--no-write", action="store_true", help="do not write a JSON result")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    benches = discover()
    if args.only:
        benches = [b for b in benches if any(s.lower() in b.name.lower() for s in args.only)]
    if args.list or not benches:
        for b in benches:
            print(f"{b.name:20s} {b.description}")
        return 0 if benches else 2
    repeats = args.repeats or (1 if args.smoke else 7)
    cfg = Config(smoke=args.smoke, repeats=max(repeats, 1), warmup=1)
    mi_shadeedit.register(args.variant)
    machine = describe()
    print(f"machine: {machine_line(machine)}")
    print(f"mode: {'smoke' if cfg.smoke else 'full'}, {cfg.repeats} repeats (medians)\n")
    rows, errors, skipped = [], [], []
    start = time.perf_counter()
    for b in benches:
        t0 = time.perf_counter()
        # The descriptions name the full sizes; a smoke run's rows name the tiny ones it used.
        size = " [smoke: tiny sizes, as the rows say]" if cfg.smoke else ""
        print(f"{b.name}: {b.description}{size}", flush=True)
        try:
            for row in b.fn(cfg):
                if cfg.smoke and row.met is not None:
                    # Targets are about the full sizes; a smoke run only proves the code runs.
                    row.info["met_at_smoke_size"], row.met = row.met, None
                rows.append(row)
                print(console_line(row), flush=True)
        except MissingExtra as e:  # an optional part this environment lacks: said, not failed
            skipped.append({"benchmark": b.name, "why": str(e)})
            print(f"  {b.name}: skipped the rest, {e}", flush=True)
        except Exception:  # report and go on: one broken benchmark must not hide the others
            errors.append({"benchmark": b.name, "error": traceback.format_exc()})
            print(f"  {b.name} FAILED:\n{traceback.format_exc()}", file=sys.stderr, flush=True)
        print(f"  ({time.perf_counter() - t0:.1f} s)\n", flush=True)
    result = {
        "suite": "mi_shadeedit",
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "smoke": cfg.smoke,
        "repeats": cfg.repeats,
        "total_s": time.perf_counter() - start,
        "machine": machine,
        "rows": [r.to_dict() for r in rows],
        "errors": errors,
        "skipped": skipped,
    }
    if args.markdown:
        print(markdown_table(result["rows"]) + "\n")
    if not args.no_write:
        path = write_result(result, RESULTS)
        print(f"wrote {path}")
    left_out = f", {len(skipped)} skipped (an extra not installed)" if skipped else ""
    print(f"total {result['total_s']:.1f} s; {len(errors)} benchmark(s) failed{left_out}")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
