"""The contact-field network: shapes, index precomputation, equivariance, parameter count."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learning.clouds import compose_cloud, tactile_grid
from learning.net_config import N_POINTS, NetConfig, SAConfig
from learning.ops import precompute_indices
from learning.pointnet2 import ContactFieldNet, count_parameters, tool_points

#: trainable parameters of the appendix network (1x1 convs without bias, each followed by BatchNorm)
APPENDIX_PARAMS = 441_252


def _cloud(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    tool = rng.normal(0, 0.02, (256, 3)) + [0.5, 0.0, 0.03]
    env = np.c_[rng.uniform(0.4, 0.6, (512, 2)) - [0.0, 0.1], np.zeros(512)]
    markers = rng.normal(0, 0.01, (126, 3)) + [0.5, 0.0, 0.1]
    return compose_cloud(tool, env, markers, rng.normal(0, 1e-3, (5, 2, 63, 3)))


@pytest.fixture(scope="module")
def appendix_net() -> ContactFieldNet:
    torch.manual_seed(0)
    return ContactFieldNet().eval()


@pytest.fixture(scope="module")
def clouds() -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(0)
    xs, fs = zip(*[_cloud(rng) for _ in range(2)], strict=True)
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(fs))


def test_parameter_count_of_the_appendix_config(appendix_net: ContactFieldNet) -> None:
    assert count_parameters(appendix_net) == APPENDIX_PARAMS
    # tactile-2d adds the grid CNN and widens FP1's input by the embedding
    assert count_parameters(ContactFieldNet(NetConfig(tactile_2d=True))) > APPENDIX_PARAMS


def test_output_shapes_and_ranges(appendix_net: ContactFieldNet, clouds: tuple[torch.Tensor, torch.Tensor]) -> None:
    xyz, feats = clouds
    with torch.no_grad():
        prob, force = appendix_net(xyz, feats)
    assert xyz.shape == (2, N_POINTS, 3) and feats.shape == (2, N_POINTS, 16)
    assert prob.shape == (2, N_POINTS) and force.shape == (2, N_POINTS, 3)
    assert bool(((prob >= 0) & (prob <= 1)).all()) and torch.isfinite(force).all()
    assert tool_points(prob).shape == (2, 256) and tool_points(force).shape == (2, 256, 3)


def test_precomputed_indices_give_identical_outputs(
    appendix_net: ContactFieldNet, clouds: tuple[torch.Tensor, torch.Tensor]
) -> None:
    xyz, feats = clouds
    per_sample = [precompute_indices(x.numpy(), appendix_net.config) for x in xyz]  # as a loader would
    ix = {k: torch.stack([d[k] for d in per_sample]) for k in per_sample[0]}
    with torch.no_grad():
        a = appendix_net(xyz, feats)
        b = appendix_net(xyz, feats, indices=ix)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])


def _small(**kw: object) -> NetConfig:
    base = dict(
        sa1=SAConfig(32, 0.3, 64, (16, 16)),
        sa2=SAConfig(8, 0.6, 32, (16, 32)),
        sa3_mlp=(32,),
        fp1_mlp=(32,),
        fp2_mlp=(32,),
        fp3_mlp=(32,),
        prob_head=(16, 1),
        force_head=(16, 3),
        n_tool=16,
    )
    base.update(kw)
    return NetConfig(**base)


def test_permuting_points_permutes_outputs() -> None:
    # FPS depends on geometry once its start (index 0) is fixed, and balls holding fewer points than
    # nsample are order-free sets under max-pooling: the network is then permutation-equivariant
    torch.manual_seed(1)
    net = ContactFieldNet(_small()).eval()
    xyz, feats = torch.rand(1, 64, 3), torch.randn(1, 64, 16)
    perm = torch.cat([torch.zeros(1, dtype=torch.long), 1 + torch.randperm(63)])
    with torch.no_grad():
        p, f = net(xyz, feats)
        pp, fp = net(xyz[:, perm], feats[:, perm])
    torch.testing.assert_close(pp, p[:, perm], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fp, f[:, perm], rtol=1e-5, atol=1e-6)


def test_tactile_2d_uses_the_grids() -> None:
    torch.manual_seed(2)
    net = ContactFieldNet(_small(tactile_2d=True)).eval()
    xyz, feats = torch.rand(2, 64, 3), torch.zeros(2, 64, 16)
    grid = torch.from_numpy(
        np.stack([tactile_grid(np.random.default_rng(i).normal(size=(5, 2, 63, 3))) for i in range(2)])
    )
    assert grid.shape == (2, 2, 15, 7, 9)
    with torch.no_grad():
        p1, _ = net(xyz, feats, tactile=grid)
        p2, _ = net(xyz, feats, tactile=2 * grid)
    assert p1.shape == (2, 64) and not torch.allclose(p1, p2)
    with pytest.raises(ValueError):
        net(xyz, feats)
