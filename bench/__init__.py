"""Benchmarks of the SCF pipeline: throughput as ratios against the raw library calls (see bench/README.md)."""

BENCHMARKS: tuple[str, ...] = ("simulate", "tactile", "label_prob", "label_force", "label_real", "train")
