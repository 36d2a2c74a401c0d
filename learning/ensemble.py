"""An ensemble of contact-field networks: K members of one config, trained from their own seeds, whose predictions
are averaged (`train.members`, docs/decisions.md #58).

Why: over training seeds the benchmark's figures spread as widely as the effects they must show; the members' mean
probability and force spread less than any one member's. Each member's calibrated threshold is folded into its own
probability head (train.fold_threshold), so every member decides at 0.5 and the mean does too; the force gains are
folded likewise, so the mean force needs no gain of its own.
"""

from __future__ import annotations

import torch
from torch import nn

from learning.pointnet2 import ContactFieldNet, NetConfig

#: the prefix of every member's parameters in an ensemble's state_dict (a single network's keys carry none)
PREFIX = "members."


class ContactFieldEnsemble(nn.Module):
    """K ContactFieldNets of one config; `forward` -> the mean of their (prob (B, N), force (B, N, 3))."""

    def __init__(self, config: NetConfig, members: int) -> None:
        super().__init__()
        if members < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {members}")
        self.config = config
        self.members = nn.ModuleList(ContactFieldNet(config) for _ in range(members))

    @classmethod
    def of(cls, networks: list[ContactFieldNet]) -> ContactFieldEnsemble:
        """The ensemble of these trained networks (their weights copied in, in order)."""
        ensemble = cls(networks[0].config, len(networks))
        for member, net in zip(ensemble.members, networks, strict=True):
            member.load_state_dict(net.state_dict())
        return ensemble

    def forward(
        self,
        xyz: torch.Tensor,
        feats: torch.Tensor,
        indices: dict[str, torch.Tensor] | None = None,
        tactile: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        outs = [m(xyz, feats, indices, tactile) for m in self.members]
        return torch.stack([p for p, _ in outs]).mean(0), torch.stack([f for _, f in outs]).mean(0)


def network(config: NetConfig, members: int | None) -> ContactFieldNet | ContactFieldEnsemble:
    """The network a model directory of `members` (None or 1: a single network) holds."""
    return ContactFieldNet(config) if members in (None, 1) else ContactFieldEnsemble(config, int(members))


def member_states(state: dict[str, torch.Tensor], members: int | None) -> list[dict[str, torch.Tensor]]:
    """Each member's state_dict from a model directory's (a single network's is its one member's)."""
    if members in (None, 1):
        return [state]
    k = int(members)
    out: list[dict[str, torch.Tensor]] = [{} for _ in range(k)]
    for key, value in state.items():
        index, _, rest = key.removeprefix(PREFIX).partition(".")
        if not key.startswith(PREFIX) or not index.isdigit() or int(index) >= k:
            raise ValueError(f"weights.pt: {key}: expected the parameters of {k} members ({PREFIX}0 ..), found this")
        out[int(index)][rest] = value
    if not all(out):
        raise ValueError(f"weights.pt: expected the parameters of {k} members, found {sum(map(bool, out))}")
    return out
