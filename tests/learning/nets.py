"""A small contact-field network config for the learning tests: the paper's layout at a few dozen channels,
its radii at the scale of a tool's points (a few cm), 32 tool points."""

from __future__ import annotations

from learning.net_config import NetConfig, SAConfig

SMALL_NET = NetConfig(
    sa1=SAConfig(32, 0.01, 16, (16, 16)),
    sa2=SAConfig(8, 0.03, 16, (16, 32)),
    sa3_mlp=(32,),
    fp1_mlp=(32,),
    fp2_mlp=(32,),
    fp3_mlp=(32,),
    prob_head=(16, 1),
    force_head=(16, 3),
    n_tool=32,
)
