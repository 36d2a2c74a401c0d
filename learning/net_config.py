"""The contact-field network's hyper-parameters and cloud layout, below the network (learning/pointnet2.py) and
its index ops (learning/ops.py), which both read them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: cloud layout (docs/design.md 7): tool points first, then environment, then tactile markers
N_TOOL, N_ENV, N_TACTILE = 256, 512, 126
N_POINTS = N_TOOL + N_ENV + N_TACTILE
#: marker grid of one pad (physics/pads.py: 7 rows x 9 columns, index = row * 9 + col), 2 pads
PADS, GRID_ROWS, GRID_COLS = 2, 7, 9


@dataclass(frozen=True)
class SAConfig:
    npoint: int
    radius: float
    nsample: int
    mlp: tuple[int, ...]


@dataclass(frozen=True)
class NetConfig:
    """Network hyperparameters; the defaults are the paper appendix's numbers."""

    in_channels: int = 16  # 1 type channel + 15 tactile-history channels
    sa1: SAConfig = field(default_factory=lambda: SAConfig(512, 0.02, 32, (32, 32, 64)))
    sa2: SAConfig = field(default_factory=lambda: SAConfig(128, 0.04, 64, (64, 64, 128)))
    sa3_mlp: tuple[int, ...] = (128, 128, 256)
    fp1_mlp: tuple[int, ...] = (256, 256)
    fp2_mlp: tuple[int, ...] = (256, 128)
    fp3_mlp: tuple[int, ...] = (128, 128, 128)
    prob_head: tuple[int, ...] = (64, 32, 1)
    force_head: tuple[int, ...] = (64, 32, 3)
    n_tool: int = N_TOOL
    # initial contact probability of every point (RetinaNet's prior init of the focal-loss head): a
    # random head starts at p = 0.5 everywhere, and its first steps are spent unlearning "all contact";
    # the train stage replaces it by the loss's optimal constant on its labels (losses.optimal_constant)
    prob_prior: float = 0.02
    # relative offsets divided by the ball radius: world coordinates in metres make raw offsets
    # (<= 2 cm) ~100x smaller than the type channel they are concatenated with
    normalize_xyz: bool = True
    # tactile-2d variant: CNN over the marker grids, embedding concatenated to the global feature
    tactile_2d: bool = False
    tactile_channels: int = 15  # per pad: 5 history steps x (u_x, u_y, e)
    tactile_cnn: tuple[int, ...] = (32, 64)
    tactile_embed: int = 64

    def __post_init__(self) -> None:
        if self.prob_head[-1] != 1 or self.force_head[-1] != 3:
            raise ValueError("heads must end in 1 (probability) and 3 (force) channels")
        if not 0.0 < self.prob_prior < 1.0:
            raise ValueError(f"prob_prior must lie in (0, 1), got {self.prob_prior}")
