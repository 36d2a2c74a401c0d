"""Benchmarks of the SCF pipeline: throughput as ratios against the raw library calls (see bench/README.md)."""

BENCHMARKS: tuple[str, ...] = ("simulate", "tactile", "label_prob", "label_force", "label_real", "train")
OPT_IN: tuple[str, ...] = ("scaling",)  # run only when named (minutes of subprocess runs, not a ratio vs raw)
