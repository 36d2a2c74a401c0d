"""Named random streams: ctx.rng("name", i) is item RNG_STREAMS[name] + i of the stage's generators."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.context import StageContext
from pipeline.registry import STAGES, get_stage
from pipeline.runtime import item_rng
from schemas.params import Params


def _ctx(name: str) -> StageContext:
    stage = get_stage(name)
    return StageContext(
        stage=stage,
        params=Params(),
        params_path=Path("params.yaml"),
        root=Path("."),
        staging=None,
        streams=stage.rng_streams(),
    )


def test_a_named_stream_is_the_index_it_names() -> None:
    ctx = _ctx("evaluate")
    want = item_rng(Params().seed, "evaluate", 200 + 2).random(4)
    np.testing.assert_array_equal(ctx.rng("bootstrap", 2).random(4), want)
    np.testing.assert_array_equal(ctx.rng(7).random(4), ctx.rng("clouds").random(4))


def test_an_undeclared_stream_is_refused() -> None:
    with pytest.raises(RuntimeError, match="no random stream 'bootstrapp'"):
        _ctx("evaluate").rng("bootstrapp")
    with pytest.raises(TypeError):
        _ctx("evaluate").rng(3, 1)


@pytest.mark.parametrize("name", [s.name if not s.variants else f"{s.name}@{s.variants[0]}" for s in STAGES])
def test_the_streams_of_a_stage_do_not_overlap(name: str) -> None:
    """No two names of a stage start at one index (the indices after each are the stage module's to keep apart)."""
    starts = sorted(get_stage(name).rng_streams().values())
    assert len(set(starts)) == len(starts)
