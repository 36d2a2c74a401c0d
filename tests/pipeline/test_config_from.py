"""The one adapter from params to the domain: same names, no silent renames, defaults stated once."""

from __future__ import annotations

import dataclasses

import pytest

from physics.diagnose import DiagnoseConfig
from physics.pseudo_labels import HeuristicParams
from physics.sensor import FilterConfig
from schemas.base import config_from
from schemas.params import Params
from schemas.params.sensor import FilterParams


def test_fields_come_by_name_and_given_ones_win() -> None:
    p = Params()
    h = config_from(HeuristicParams, p.label_real.model_copy(update={"noise_k": 4.0}), p.label_prob, half_gap=0.007)
    assert (h.eps, h.noise_k, h.k, h.half_gap) == (p.label_real.eps, 4.0, p.label_prob.k, 0.007)
    assert config_from(FilterConfig, FilterParams(spatial_sigma=0.5)) == FilterConfig(spatial_sigma=0.5)


def test_a_name_the_domain_lacks_is_refused() -> None:
    with pytest.raises(TypeError, match="has no field k_shape"):
        config_from(HeuristicParams, Params().label_real, k_shape=1.7)


@pytest.mark.parametrize(
    ("domain", "section"), [(FilterConfig, Params().sensor.filters), (DiagnoseConfig, Params().diagnose)]
)
def test_the_domain_defaults_are_the_sections(domain: type, section: object) -> None:
    assert config_from(domain, section) == domain()
    assert all(f.name in type(section).model_fields for f in dataclasses.fields(domain) if f.name != "seed")
