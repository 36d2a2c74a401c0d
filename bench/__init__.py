"""Benchmarks of the SCF pipeline: throughput as ratios against the raw library calls (see bench/README.md)."""

from pipeline.cpu import pin

pin()  # the stages' CPU code path (pipeline/cpu.py); SCF_CPU_DISPATCH=native measures each library's fastest

BENCHMARKS: tuple[str, ...] = (
    "simulate",
    "tactile",
    "label_prob",
    "label_force",
    "label_real",
    "train",
    "policy_fields",
)
OPT_IN: tuple[str, ...] = ("scaling", "cpu_pin")  # run only when named (minutes of subprocess runs, not a ratio vs raw)
