"""train.seed and train.data_seed: which of the training's random sources each one moves."""

from __future__ import annotations

from learning.fit import EPOCH_SPAN, epoch_index, torch_seed
from schemas.params.train import TrainParams


def test_train_seed_moves_the_epoch_stream_and_torch_unless_a_data_seed_is_given():
    base = TrainParams()
    assert [epoch_index(base, e) for e in (0, 3)] == [0, 3]  # the default run's stream, as it always was
    assert epoch_index(TrainParams(seed=2), 3) == 3 + 2 * EPOCH_SPAN
    # the data seed alone moves the augmentations and batch order; the weights stay the default run's
    only_data = TrainParams(seed=0, data_seed=4)
    assert epoch_index(only_data, 3) == 3 + 4 * EPOCH_SPAN
    assert torch_seed(11, only_data.seed) == 11
    # the seed with the data held: other weights, the default run's batches
    only_init = TrainParams(seed=5, data_seed=0)
    assert epoch_index(only_init, 3) == 3
    assert torch_seed(11, only_init.seed) != 11
    assert epoch_index(TrainParams(seed=5, data_seed=5), 1) == epoch_index(TrainParams(seed=5), 1)
