"""A tiny training run learns a rule, is bitwise reproducible, and checkpoints round-trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from learning.clouds import Batch, Sample, iterate_batches, with_indices
from learning.losses import LossConfig
from learning.metrics import f1_pooled
from learning.pointnet2 import ContactFieldNet
from learning.train import (
    History,
    OptimConfig,
    _Warmup,
    batch_loss,
    load_checkpoint,
    predict_batches,
    recalibrate_batchnorm,
    save_checkpoint,
    train,
)
from tests.learning.nets import SMALL_NET

CFG = SMALL_NET
N_TOOL = 32
EPOCHS = 50


def _sample(rng: np.random.Generator) -> Sample:
    """32 tool points above a table patch of 32 points; contact (and a 1 N normal force) where z < 2 mm."""
    tool = np.c_[rng.uniform(0, 0.03, (N_TOOL, 2)), rng.uniform(0, 0.006, N_TOOL)]
    env = np.c_[rng.uniform(0, 0.03, (32, 2)), np.zeros(32)]
    feats = np.zeros((64, 16), np.float32)
    feats[N_TOOL:, 0] = 1.0
    contact = (tool[:, 2] < 0.002).astype(np.float32)
    force = np.zeros((N_TOOL, 3), np.float32)
    force[:, 2] = contact
    return with_indices(Sample(np.concatenate([tool, env]).astype(np.float32), feats, contact, force), CFG)


SAMPLES = [_sample(np.random.default_rng(i)) for i in range(8)]


def _loader(split: str, epoch: int) -> list[Batch]:
    if split == "val":
        return list(iterate_batches(SAMPLES[:4], 4))
    return list(iterate_batches(SAMPLES, 4, np.random.default_rng(epoch)))


def _run(
    epochs: int = EPOCHS, init: dict[str, torch.Tensor] | None = None, lr: float = 3e-3
) -> tuple[ContactFieldNet, History]:
    torch.manual_seed(0)
    model = ContactFieldNet(CFG)
    hist = train(model, _loader, LossConfig(), OptimConfig(lr=lr, weight_decay=0.0), epochs, seed=0, init_state=init)
    return model, hist


@pytest.fixture(scope="module")
def two_runs() -> tuple[tuple[ContactFieldNet, History], tuple[ContactFieldNet, History]]:
    return _run(), _run()


def test_training_learns_the_rule(two_runs: tuple) -> None:
    (model, hist), _ = two_runs
    assert len(hist.train_loss) == len(hist.val_loss) == len(hist.lr) == EPOCHS
    assert hist.train_loss[-1] < hist.train_loss[0] / 5
    assert hist.val_loss[-1] < hist.val_loss[0] / 5
    prob, force = predict_batches(model, iterate_batches(SAMPLES, 4))
    gt = np.stack([s.prob for s in SAMPLES])
    assert prob.shape == (8, 64) and force.shape == (8, 64, 3)
    assert f1_pooled(prob[:, :N_TOOL], gt) > 0.7
    assert hist.best_state is not None and 0 <= hist.best_epoch < EPOCHS


def test_training_is_bitwise_deterministic(two_runs: tuple) -> None:
    (m1, h1), (m2, h2) = two_runs
    assert h1.train_loss == h2.train_loss and h1.val_loss == h2.val_loss
    s1, s2 = m1.state_dict(), m2.state_dict()
    assert all(torch.equal(s1[k], s2[k]) for k in s1)
    assert not torch.are_deterministic_algorithms_enabled()  # the caller's setting is restored


def test_fine_tune_weight_interpolates_back_towards_the_start(two_runs: tuple) -> None:
    """WiSE-FT: with fine_tune_weight w, the model returned is (1 - w) x where it started + w x what the same
    run returns at w = 1, every float parameter and BatchNorm statistic alike; counts stay the run's."""
    (start, _), _ = two_runs
    init = {k: v.clone() for k, v in start.state_dict().items()}

    def fine_tune(w: float) -> dict[str, torch.Tensor]:
        torch.manual_seed(0)
        model = ContactFieldNet(CFG)
        train(
            model,
            _loader,
            LossConfig(),
            OptimConfig(lr=1e-3, weight_decay=0.0, fine_tune_weight=w),
            3,
            seed=1,
            init_state=init,
        )
        return model.state_dict()

    full, half = fine_tune(1.0), fine_tune(0.5)
    moved = [k for k in full if full[k].is_floating_point() and not torch.equal(full[k], init[k])]
    assert any("running_var" in k for k in moved) and any(k.endswith("weight") for k in moved)
    for k, v in half.items():
        want = 0.5 * init[k] + 0.5 * full[k] if v.is_floating_point() else full[k]
        torch.testing.assert_close(v, want, rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="fine_tune_weight"):
        OptimConfig(fine_tune_weight=0.0)


def test_deterministic_mode_sets_aten_flag_and_restores_it() -> None:
    """The flag torch.use_deterministic_algorithms would set, on inside and restored after, in a process that
    never loads torch._inductor (the 1.4 s import the mode avoids)."""
    import subprocess
    import sys

    code = (
        "import sys, torch\n"
        "from learning.train import deterministic_mode\n"
        "with deterministic_mode():\n"
        "    assert torch.are_deterministic_algorithms_enabled()\n"
        "    assert torch.is_deterministic_algorithms_warn_only_enabled()\n"
        "assert not torch.are_deterministic_algorithms_enabled()\n"
        "assert not torch.is_deterministic_algorithms_warn_only_enabled()\n"
        "assert 'torch._inductor' not in sys.modules, 'inductor imported'\n"
    )
    root = Path(__file__).resolve().parents[2]
    subprocess.run([sys.executable, "-c", code], check=True, cwd=root)


def test_checkpoint_round_trip_and_stage2_fine_tuning(two_runs: tuple, tmp_path: Path) -> None:
    (model, hist), _ = two_runs
    path = tmp_path / "stage1.pt"
    save_checkpoint(model, path)
    state = load_checkpoint(path)
    fresh = ContactFieldNet(CFG)
    load_checkpoint(path, fresh)
    batch = next(iterate_batches(SAMPLES, 8))
    a, b = predict_batches(model, [batch]), predict_batches(fresh, [batch])
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    # stage 2 starts where stage 1 ended: its first epoch is already near the stage-1 loss
    _, h2 = _run(epochs=2, init=state, lr=5e-6)
    assert h2.train_loss[0] < hist.train_loss[0] / 3
    assert h2.lr[0] == 5e-6


def test_tiny_run_beats_the_base_rate_by_a_clear_margin(two_runs: tuple) -> None:
    (model, _), _ = two_runs
    prob, _ = predict_batches(model, iterate_batches(SAMPLES, 4))
    gt = np.stack([s.prob for s in SAMPLES])
    base_rate = float((gt >= 0.5).mean())  # F1 of calling every point a contact = 2 r / (1 + r)
    assert f1_pooled(prob[:, :N_TOOL], gt) > 2 * base_rate / (1 + base_rate) + 0.3


def test_recalibrated_batchnorm_matches_train_mode_statistics() -> None:
    """A few steps at momentum 0.1 leave running stats off; recalibration makes eval mode = train mode."""
    torch.manual_seed(0)
    model = ContactFieldNet(CFG)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    batch = next(iterate_batches(SAMPLES, 8))
    for _ in range(3):
        loss = batch_loss(model.train(), batch, LossConfig())["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    def outputs(train_mode: bool) -> torch.Tensor:
        model.train(train_mode)
        with torch.no_grad():
            return model.forward_raw(batch.xyz, batch.feats, batch.indices)[0]

    before = (outputs(False) - outputs(True)).abs().max()
    assert recalibrate_batchnorm(model, [batch]) == 1
    assert not model.training
    after = (outputs(False) - outputs(True)).abs().max()
    assert after < 0.05 * before  # the rest: unbiased running variances against the biased batch ones
    state = {k: v.clone() for k, v in model.state_dict().items()}
    assert recalibrate_batchnorm(model, []) == 0  # nothing seen: the statistics stay as they were
    assert all(torch.equal(state[k], v) for k, v in model.state_dict().items())
    # capped at max_samples: batches after the cap are not read, the statistics are those of the first
    other = next(iterate_batches(SAMPLES[:4], 4))
    recalibrate_batchnorm(model, [batch])
    first = {k: v.clone() for k, v in model.state_dict().items()}
    assert recalibrate_batchnorm(model, [batch, other], max_samples=batch.size) == 1
    assert all(torch.equal(first[k], v) for k, v in model.state_dict().items())


def test_warmup_ramps_the_lr_linearly_then_hands_over() -> None:
    seen: list[float] = []
    model = ContactFieldNet(CFG)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    warm = _Warmup(opt, 4)
    original = opt.step

    def spy() -> None:
        seen.append(opt.param_groups[0]["lr"])
        original()

    opt.step = spy
    for _ in range(6):
        warm.step()
    assert seen == pytest.approx([0.025, 0.05, 0.075, 0.1, 0.1, 0.1])
    assert opt.param_groups[0]["lr"] == 0.1  # the scheduler's lr is left as it was


def test_weight_average_is_the_mean_of_the_averaged_steps() -> None:
    # record the parameters after every optimizer step of a plain run, then average the last three
    model = ContactFieldNet(CFG)
    seen: list[dict[str, torch.Tensor]] = []
    original = torch.optim.AdamW.step

    def spy(self: torch.optim.AdamW, *args: object, **kwargs: object) -> object:
        out = original(self, *args, **kwargs)
        seen.append({k: v.detach().clone() for k, v in model.named_parameters()})
        return out

    torch.optim.AdamW.step = spy
    try:
        train(model, _loader, LossConfig(), OptimConfig(lr=1e-3, average_from=1), epochs=2, seed=0)
    finally:
        torch.optim.AdamW.step = original
    assert len(seen) == 4  # 8 samples, batch 4, 2 epochs
    for name, value in model.named_parameters():
        expected = torch.stack([s[name] for s in seen[1:]]).mean(0)
        assert torch.allclose(value, expected, atol=1e-6), name
    assert not torch.equal(dict(model.named_parameters())["prob_head.out.bias"], seen[-1]["prob_head.out.bias"])
