"""python -m bench [NAME ...] [--profile]: run all benchmarks (or the named ones), print the table,
write every figure to bench/out/<name>.json. --profile also writes a cProfile listing per benchmark to
bench/out/<name>.prof.txt (profiled timings are slower; the table still prints them)."""

from __future__ import annotations

import argparse
import cProfile
import importlib
import io
import json
import math
import pstats
import sys
import time
from pathlib import Path
from typing import Any

from bench import BENCHMARKS, OPT_IN
from bench._common import fmt, machine

OUT = Path(__file__).resolve().parent / "out"
HEADER = f"{'benchmark':<32} {'unit':<14} {'ours':>12} {'raw':>12} {'ratio':>7}  {'target':<8} {'ok':<4}"


def _line(r: dict[str, Any]) -> str:
    ok = "" if r["target_met"] is None else ("yes" if r["target_met"] else "MISS")
    return (
        f"{r['name']:<32} {r['unit']:<14} {fmt(r['ours']):>12} {fmt(r['raw']):>12} "
        f"{r['ratio']:>7.3f}  {r['target_text']:<8} {ok:<4}"
    )


def _clean(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if hasattr(x, "item") and callable(x.item):  # numpy scalars
        return _clean(x.item())
    return x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__.split("\n", 1)[0])
    ap.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help=f"benchmarks to run (default all): {', '.join(BENCHMARKS)}; only when named: {', '.join(OPT_IN)}",
    )
    ap.add_argument("--profile", action="store_true", help="also write bench/out/<name>.prof.txt (cProfile)")
    args = ap.parse_args(argv)
    unknown = [n for n in args.names if n not in BENCHMARKS + OPT_IN]
    if unknown:
        ap.error(f"unknown benchmark(s) {', '.join(unknown)}; expected some of {', '.join(BENCHMARKS + OPT_IN)}")
    names = args.names or list(BENCHMARKS)
    OUT.mkdir(parents=True, exist_ok=True)
    m = machine()
    print(
        f"machine: {m['cpu']} | {m['platform']} | os.cpu_count()={m['cpu_count']} usable={m['usable_cpus']} "
        f"| load {m['loadavg_1_5_15']} | python {m['python']} numpy {m['numpy']}",
        flush=True,
    )
    print(HEADER)
    print("-" * len(HEADER), flush=True)
    misses = []
    start = time.perf_counter()
    for name in names:
        mod = importlib.import_module(f"bench.{name}")
        t0 = time.perf_counter()
        prof = cProfile.Profile() if args.profile else None
        if prof:
            prof.enable()
        result = mod.run()
        if prof:
            prof.disable()
            buf = io.StringIO()
            pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(60)
            (OUT / f"{name}.prof.txt").write_text(buf.getvalue())
        elapsed = time.perf_counter() - t0
        for r in result["rows"]:
            print(_line(r), flush=True)
            if r["target_met"] is False:
                misses.append(r["name"])
        doc = {"benchmark": name, "elapsed_s": elapsed, "profiled": bool(prof), "machine": machine(), **result}
        (OUT / f"{name}.json").write_text(json.dumps(_clean(doc), indent=2) + "\n")
    print("-" * len(HEADER))
    print(
        f"total {time.perf_counter() - start:.1f} s; "
        f"figures in {OUT.relative_to(Path.cwd()) if OUT.is_relative_to(Path.cwd()) else OUT}/"
        + (f"; below target: {', '.join(misses)}" if misses else "")
    )
    return 0  # a missed target is a finding to read, not a failure of the run


if __name__ == "__main__":
    sys.exit(main())
