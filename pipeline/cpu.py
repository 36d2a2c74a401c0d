"""One CPU code path for the numerical libraries, so the same params give the same bytes on every x86-64 CPU.

numpy, OpenBLAS (numpy's and scipy's) and MKL (torch's) each pick kernels for the CPU they find, and the
kernels round differently: on an AVX-512 machine numpy's exp/arctan2/sort kernels and OpenBLAS's SkylakeX
LAPACK each move bytes of the data stages, and MKL's branch moves trained weights (docs/reproducibility.md
measures each). Every library reads its choice from an environment variable when
it loads, so `pin()` must run before the first import of numpy or torch in the process: the `scf` entry
point (commands/__init__.py), the tests' conftest and bench/ call it first, and stage processes started by
`scf run` or `dvc repro` inherit the environment.

A variable already set is never changed: the user's or the machine's value wins (OPENBLAS_CORETYPE is set
on processors whose OpenBLAS otherwise computes wrong results). `SCF_CPU_DISPATCH=native` turns the pins
off for a process that wants each library's fastest kernels and accepts other bytes.
"""

from __future__ import annotations

import os
import platform
import sys
import warnings
from pathlib import Path

OPT_OUT = "SCF_CPU_DISPATCH"

# The AVX2 + FMA level (x86-64-v3) every supported x86-64 CPU of the last decade runs; a wider path is
# faster on some CPUs but has other bytes.
NUMPY_DISABLED = "X86_V4 AVX512_ICL AVX512_SPR"  # numpy >= 2.4's dispatch targets above x86-64-v3
PINS: dict[str, str] = {
    "NPY_DISABLE_CPU_FEATURES": NUMPY_DISABLED,
    "OPENBLAS_CORETYPE": "Haswell",  # only where the machine leaves OpenBLAS to detect its kernels itself
    # MKL's widest path on Intel; MKL_CBWR's reproducible branch would be no pin here, since on non-Intel CPUs
    # MKL takes its AUTO branch (and it moved this AMD machine's weights off the AVX2 record)
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
    "ATEN_CPU_CAPABILITY": "avx2",  # torch's own vectorised kernels
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # torch's oneDNN convolutions and matmuls
}
_V3_FLAGS = {"avx2", "fma", "bmi2", "f16c"}


def _has_v3() -> bool:
    """Whether this CPU runs the pinned (x86-64-v3) path; False off x86-64 or where /proc/cpuinfo is not."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    flags = next((line.split(":", 1)[1].split() for line in text.splitlines() if line.startswith("flags")), [])
    return _V3_FLAGS <= set(flags)


def pin(environ: dict[str, str] | None = None) -> dict[str, str]:
    """Set every pin the environment leaves unset; return the ones set. Call before numpy or torch load."""
    env = os.environ if environ is None else environ
    if env.get(OPT_OUT, "").strip().lower() == "native" or not _has_v3():
        return {}
    set_now = {k: v for k, v in PINS.items() if k not in env}
    loaded = [m for m in ("numpy", "torch") if m in sys.modules] if environ is None and set_now else []
    if loaded:  # too late for the libraries already loaded: they read their variable once, at load
        warnings.warn(
            f"{', '.join(loaded)} loaded before scf pinned the CPU code path: this process may write "
            "other bytes than dvc.lock records on this CPU (import pipeline.cpu and call pin() first)",
            RuntimeWarning,
            stacklevel=2,
        )
    env.update(set_now)
    return set_now


def unpinned(environ: dict[str, str]) -> dict[str, str]:
    """`environ` without the pins and the opt-out: the widest code path a caller can ask for. OPENBLAS_* stay
    as the machine set them (never changed; module docstring)."""
    return {k: v for k, v in environ.items() if (k not in PINS or k.startswith("OPENBLAS_")) and k != OPT_OUT}


def family() -> dict[str, str]:
    """The code path of the data stages in this process (numpy's dispatch, OpenBLAS's kernels): what their bytes
    depend on. (torch's is `torch.backends.cpu.get_cpu_capability()` and MKL's; only training reads them.)"""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return {
        "machine": platform.machine().lower(),
        "numpy": " ".join(t for t in __cpu_dispatch__ if __cpu_features__.get(t)) or "baseline",
        "openblas": _openblas_core(),
    }


def _openblas_core() -> str:
    """The kernel family numpy's bundled OpenBLAS chose (scipy's reads the same variable)."""
    import ctypes

    import numpy as np

    libs = sorted((Path(np.__file__).parent.parent / "numpy.libs").glob("libscipy_openblas*.so*"))
    for lib in libs:
        try:
            fn = ctypes.CDLL(str(lib)).scipy_openblas_get_corename64_
        except (OSError, AttributeError):
            continue
        fn.restype = ctypes.c_char_p
        return fn().decode().strip()
    return "unknown"
