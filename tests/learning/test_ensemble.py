"""The ensemble: its prediction is the mean of its members', its weights split back into theirs, and a one-network
model is the network itself (its bytes as before)."""

from __future__ import annotations

import pytest
import torch

from learning.ensemble import ContactFieldEnsemble, member_states, network
from learning.pointnet2 import ContactFieldNet
from tests.learning.nets import SMALL_NET

CFG = SMALL_NET


def _nets(k: int) -> list[ContactFieldNet]:
    nets = []
    for i in range(k):
        torch.manual_seed(i)
        net = ContactFieldNet(CFG).eval()
        with torch.no_grad():  # heads far from their start, so members disagree
            torch.nn.init.normal_(net.force_head.out.weight)
            net.prob_head.out.weight.mul_(20.0)
        nets.append(net)
    return nets


def test_the_ensemble_predicts_its_members_mean() -> None:
    nets = _nets(3)
    ensemble = ContactFieldEnsemble.of(nets).eval()
    xyz, feats = torch.rand(2, 64, 3) * 0.03, torch.randn(2, 64, CFG.in_channels)
    with torch.no_grad():
        outs = [n(xyz, feats) for n in nets]
        prob, force = ensemble(xyz, feats)
    assert torch.allclose(prob, sum(p for p, _ in outs) / 3, atol=1e-6)
    assert torch.allclose(force, sum(f for _, f in outs) / 3, atol=1e-6)
    assert not torch.allclose(outs[0][0], outs[1][0])  # a mean of equal members would prove nothing


def test_weights_round_trip_through_a_model_directory_layout() -> None:
    nets = _nets(2)
    state = ContactFieldEnsemble.of(nets).state_dict()
    loaded = network(CFG, 2)
    loaded.load_state_dict(state)
    for net, member_state in zip(nets, member_states(state, 2), strict=True):
        assert member_state.keys() == net.state_dict().keys()
        assert all(torch.equal(member_state[k], v) for k, v in net.state_dict().items())
    single = network(CFG, None)
    one = nets[0].state_dict()
    assert type(single) is ContactFieldNet and member_states(one, None)[0] is one


def test_one_member_is_refused_as_an_ensemble() -> None:
    with pytest.raises(ValueError, match="at least 2 members"):
        ContactFieldEnsemble(CFG, 1)


def test_a_state_of_another_member_count_is_refused() -> None:
    state = ContactFieldEnsemble.of(_nets(2)).state_dict()
    with pytest.raises(ValueError, match="expected the parameters of 3 members, found 2"):
        member_states(state, 3)
    with pytest.raises(ValueError, match="sa1.x: expected the parameters of 2 members"):
        member_states({"sa1.x": torch.zeros(1)}, 2)


def test_members_draw_seeds_and_streams_of_their_own() -> None:
    """Member 0 is the one-network model's seed and stream; the others' never meet another train.seed's (torch_seed
    derives those from the same numbers)."""
    import numpy as np

    from learning.fit import member_seed, member_stream, torch_seed

    base = 11
    rng = np.random.default_rng(5)
    assert member_seed(torch_seed(base, 3), 0) == torch_seed(base, 3) and member_stream(rng, 0) is rng
    members = {member_seed(torch_seed(base, s), m) for s in range(6) for m in range(1, 4)}
    singles = {torch_seed(base, s) for s in range(100)}
    assert len(members) == 18 and not members & singles
    a, b = member_stream(np.random.default_rng(5), 1), member_stream(np.random.default_rng(5), 2)
    assert a.integers(2**32) != b.integers(2**32)
