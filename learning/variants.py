"""The model variants of the paper's tables (docs/design.md 7): what each changes, and how it is trained.

aligned      sim pre-training then real fine-tuning (fine-tunes the sim-only checkpoint)
sim-only     sim pre-training only
real-only    real data only, from scratch
no-tactile   tactile history zeroed in the cloud (both stages)
no-prob      no contact-probability loss (both stages)
bce          binary cross-entropy instead of the focal loss (both stages)
tactile-2d   marker grids through a CNN, concatenated to the global feature (both stages)
ncf          NCF-style baseline: geometry and touch in separate encoders, late fusion — the cloud
             has no tactile points, the marker history goes through the tactile CNN (both stages)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from learning.losses import LossConfig
from learning.net_config import NetConfig
from schemas.variants import INIT_FROM


@dataclass(frozen=True)
class Variant:
    name: str
    tactile: str = "cloud"  # data.make_sample mode: cloud | none | grid
    drop_tactile_points: bool = False
    tactile_2d: bool = False
    prob_loss: str = "focal"
    use_prob: bool = True
    sim_stage: bool = True
    real_stage: bool = True
    init_from: str | None = None  # variant whose checkpoint replaces this one's sim stage

    def net_config(self, base: NetConfig) -> NetConfig:
        return replace(base, tactile_2d=self.tactile_2d)

    def loss_config(self, base: LossConfig) -> LossConfig:
        return replace(base, prob_loss=self.prob_loss, use_prob=self.use_prob)


VARIANTS: dict[str, Variant] = {
    v.name: replace(v, init_from=INIT_FROM.get(v.name))  # lineage and names: schemas/variants.py
    for v in (
        Variant("aligned"),
        Variant("sim-only", real_stage=False),
        Variant("real-only", sim_stage=False),
        Variant("no-tactile", tactile="none"),
        Variant("no-prob", use_prob=False),
        Variant("bce", prob_loss="bce"),
        Variant("tactile-2d", tactile="grid", tactile_2d=True),
        Variant("ncf", tactile="grid", tactile_2d=True, drop_tactile_points=True),
    )
}
