"""The speed cost of pinning the CPU code path (pipeline/cpu.py): every default benchmark's "ours" figure with
the pins (as every stage runs) against the same benchmark with each library's widest kernels.

Each leg is `python -m bench <the default benchmarks>` in a fresh process (the libraries read their code path
when they load, so one process cannot hold both), run one after the other:
- `pinned`: the stages' environment (numpy at X86_V3, MKL, ATen and oneDNN at AVX2; OPENBLAS_CORETYPE
  as the machine set it, else Haswell);
- `native`: SCF_CPU_DISPATCH=native, OPENBLAS_* as the machine set them;
- `native-openblas` (only where the machine sets OPENBLAS_CORETYPE): native with OPENBLAS_CORETYPE and
  OPENBLAS_L2_SIZE unset, so OpenBLAS picks its kernels itself (a measurement only: tests and CI keep them).
ratio = pinned / native (throughputs: below 1 is the pin's cost). Not in the default run (3 bench runs):
`python -m bench cpu_pin`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from bench import BENCHMARKS
from bench._common import row
from pipeline import cpu

OUT = Path(__file__).resolve().parent / "out"
LEG_OUT = OUT / "cpu_pin"


def _env(leg: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in cpu.PINS or k.startswith("OPENBLAS_")}
    if leg != "pinned":
        env[cpu.OPT_OUT] = "native"
    if leg == "native-openblas":
        env.pop("OPENBLAS_CORETYPE", None)
        env.pop("OPENBLAS_L2_SIZE", None)
    return env


def _leg(leg: str) -> dict[str, dict[str, Any]]:
    """name -> row of every benchmark line of one fresh `python -m bench` run, plus its code path."""
    probe = "from pipeline import cpu; cpu.pin(); import json; print(json.dumps(cpu.family()))"
    fam = subprocess.run([sys.executable, "-c", probe], env=_env(leg), capture_output=True, text=True, check=True)
    subprocess.run([sys.executable, "-m", "bench", *BENCHMARKS], env=_env(leg), check=True,
                   stdout=subprocess.DEVNULL)
    rows: dict[str, dict[str, Any]] = {"_family": json.loads(fam.stdout)}
    LEG_OUT.mkdir(parents=True, exist_ok=True)
    for name in BENCHMARKS:
        doc = json.loads((OUT / f"{name}.json").read_text())
        (LEG_OUT / f"{leg}-{name}.json").write_text(json.dumps(doc, indent=1))
        rows.update({r["name"]: r for r in doc["rows"]})
    return rows


def run() -> dict[str, Any]:
    legs = ["pinned", "native"] + (["native-openblas"] if "OPENBLAS_CORETYPE" in os.environ else [])
    got = {leg: _leg(leg) for leg in legs}
    out = []
    for other in legs[1:]:
        for name, r in got["pinned"].items():
            if name.startswith("_") or name not in got[other]:
                continue
            o = got[other][name]
            # a time (lower is better) turns into a throughput so every ratio reads "pinned speed / native speed"
            ours, raw = (r["ours"], o["ours"]) if r["higher_is_better"] else (1 / r["ours"], 1 / o["ours"])
            out.append(row(f"{name} [{other}]", r["unit"] if r["higher_is_better"] else f"1/({r['unit']})",
                           ours, raw))
    return {"rows": out, "families": {leg: got[leg]["_family"] for leg in legs}}
