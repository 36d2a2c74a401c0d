"""The speed cost of pinning the CPU code path (pipeline/cpu.py): every default benchmark's "ours" figure with
the pins (as every stage runs) against the same benchmark with each library's widest kernels.

Each leg runs each benchmark as `python -m bench NAME` in a fresh process (the libraries read their code path
when they load, so one process cannot hold both); the legs alternate benchmark by benchmark, so load from other
processes drifts into all of them alike:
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
    env = cpu.unpinned(dict(os.environ))
    if leg != "pinned":
        env[cpu.OPT_OUT] = "native"
    if leg == "native-openblas":
        env.pop("OPENBLAS_CORETYPE", None)
        env.pop("OPENBLAS_L2_SIZE", None)
    return env


def _family(leg: str) -> dict[str, str]:
    probe = "from pipeline import cpu; cpu.pin(); import json; print(json.dumps(cpu.family()))"
    res = subprocess.run([sys.executable, "-c", probe], env=_env(leg), capture_output=True, text=True, check=True)
    return json.loads(res.stdout)


def _bench(leg: str, name: str) -> dict[str, dict[str, Any]]:
    """line name -> row of one benchmark in a fresh process of the leg's environment."""
    subprocess.run([sys.executable, "-m", "bench", name], env=_env(leg), check=True, stdout=subprocess.DEVNULL)
    doc = json.loads((OUT / f"{name}.json").read_text())
    LEG_OUT.mkdir(parents=True, exist_ok=True)
    (LEG_OUT / f"{leg}-{name}.json").write_text(json.dumps(doc, indent=1))
    return {r["name"]: r for r in doc["rows"]}


def run() -> dict[str, Any]:
    legs = ["pinned", "native"] + (["native-openblas"] if "OPENBLAS_CORETYPE" in os.environ else [])
    got: dict[str, dict[str, Any]] = {leg: {"_family": _family(leg)} for leg in legs}
    for name in BENCHMARKS:
        for leg in legs:
            got[leg].update(_bench(leg, name))
    out = []
    for other in legs[1:]:
        for name, r in got["pinned"].items():
            if name.startswith("_") or name not in got[other]:
                continue
            o = got[other][name]
            # a time (lower is better) turns into a throughput so every ratio reads "pinned speed / native speed"
            ours, raw = (r["ours"], o["ours"]) if r["higher_is_better"] else (1 / r["ours"], 1 / o["ours"])
            out.append(row(f"{name} [{other}]", r["unit"] if r["higher_is_better"] else f"1/({r['unit']})", ours, raw))
    return {"rows": out, "families": {leg: got[leg]["_family"] for leg in legs}}
