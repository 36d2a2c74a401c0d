"""The model variants by name and their lineage: the one list the registry (the train stage's foreach, and what
a variant reads of another) and learning/variants.py (what each variant trains) both derive from."""

from __future__ import annotations

VARIANTS = ("aligned", "sim-only", "real-only", "no-tactile", "no-prob", "bce", "tactile-2d", "ncf")
#: variant -> the variant whose checkpoint replaces its sim stage (so its run reads that variant's model)
INIT_FROM: dict[str, str] = {"aligned": "sim-only"}
