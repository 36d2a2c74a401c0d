"""params.yaml is the schema's defaults spelled out; cross-field rules give one clear message."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from pipeline.params import PARAMS_HEADER, defaults_yaml, format_validation_error, load_params
from schemas.params import Params
from tests.conftest import REPO


def test_committed_params_yaml_is_the_defaults() -> None:
    assert load_params(REPO / "params.yaml") == Params()
    assert (REPO / "params.yaml").read_text() == defaults_yaml(PARAMS_HEADER)


@pytest.mark.parametrize(
    ("doc", "expected"),
    [
        ({"sensor": {"filters": {"savgol_window": 6}}}, "sensor.filters: expected an odd savgol_window > savgol_order"),
        ({"scene": {"record_hz": 25.0}}, "scene: expected record_hz to divide physics_hz * substeps"),
        ({"tools": {"points": 4096, "dense_samples": 2048}}, "tools: expected points ≤ dense_samples"),
        ({"measure": {"source": "import"}}, "measure: expected measure.path"),
    ],
)
def test_cross_field_rules(doc: dict, expected: str) -> None:
    with pytest.raises(ValidationError) as err:
        Params.model_validate(doc)
    assert expected in format_validation_error(err.value, Params, "params.yaml")


def test_paper_scale_params_are_valid_and_at_the_seeds_scale() -> None:
    from ruamel.yaml import YAML

    doc = YAML(typ="safe").load((REPO / "params" / "paper.yaml").read_text())
    assert set(doc) == set(Params.model_fields)  # DVC reads every section a stage names from the file itself
    p = load_params(REPO / "params" / "paper.yaml")
    assert 3 * p.tools.per_category == 300
    assert (p.train.sim.epochs, p.train.real.epochs, p.train.sim.batch, p.train.real.batch) == (400, 60, 320, 128)
