"""`scf effects add`: a fitted camera gain is switched on at the calibration's scale."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from commands.cli import app
from commands.effects_edit import calibrated_params


def test_gain_is_normalized_to_a_unit_response_on_the_calibrated_axis() -> None:
    fitted = {"s_x": 0.674, "s_y": 0.583, "s_z": 0.989, "theta": 0.107}
    p = calibrated_params("gain", fitted)
    assert abs(p["s_y"] * math.cos(p["theta"]) - 1.0) < 1e-12 and p["theta"] == fitted["theta"]
    np.testing.assert_allclose(
        [p["s_x"] / p["s_z"], p["s_y"] / p["s_z"]], [fitted["s_x"] / fitted["s_z"], fitted["s_y"] / fitted["s_z"]]
    )  # the anisotropy is kept
    visco = {"g": 0.3, "tau_r": 0.4}
    assert calibrated_params("viscoelastic", visco) is visco  # only the camera gain carries the free scale


def test_effects_add_writes_the_normalized_gain(workdir: Path) -> None:
    diag = workdir / "diagnose.json"
    diag.write_text(
        json.dumps(
            {
                "candidates": [
                    {
                        "name": "gain",
                        "verdict": "accepted",
                        "params": {"s_x": 0.674, "s_y": 0.583, "s_z": 0.989, "theta": 0.107},
                    }
                ]
            }
        )
    )
    res = CliRunner().invoke(app, ["effects", "add", "gain", "--from", str(diag)])
    assert res.exit_code == 0, res.output
    from pipeline.params import load_params

    (gain,) = [e for e in load_params(workdir / "params.yaml").sensor.effects if e.name == "gain"]
    assert abs(gain.params["s_y"] * math.cos(gain.params["theta"]) - 1.0) < 1e-4  # params.yaml keeps 6 digits


def test_effects_add_puts_a_gel_effect_at_its_place_in_the_diagnosed_order(workdir: Path) -> None:
    """Gel effects do not commute: diagnose found stiffening acting before dilation, and `effects add`
    inserts it there, not after the dilation already on (and appends what the order puts last)."""
    from pipeline.params import load_params

    diag = workdir / "diagnose.json"
    diag.write_text(
        json.dumps(
            {
                "order": ["stiffening", "dilation", "coupling"],
                "candidates": [
                    {"name": "dilation", "verdict": "accepted", "params": {"nu_eff": 0.07, "ell_d": 0.002}},
                    {"name": "stiffening", "verdict": "accepted", "params": {"u_max": 3e-4, "e_max": 3e-4}},
                    {"name": "coupling", "verdict": "accepted", "params": {"w": 0.3, "ell": 0.003}},
                ],
            }
        )
    )
    names = lambda: [e.name for e in load_params(workdir / "params.yaml").sensor.effects]  # noqa: E731
    before = names()
    for name in ("dilation", "stiffening", "coupling"):
        res = CliRunner().invoke(app, ["effects", "add", name, "--from", str(diag)])
        assert res.exit_code == 0, res.output
    added = [n for n in names() if n not in before]
    assert added == ["stiffening", "dilation", "coupling"]


def test_effects_remedies_lists_and_applies_what_no_effect_models(workdir: Path) -> None:
    from pipeline.params import load_params

    diag = workdir / "diagnose.json"
    diag.write_text(
        json.dumps(
            {
                "candidates": [],
                "rest": {"flag": True, "remedy": {"train.tactile_reference": "rest"}},
                "in_hand_drift": {
                    "fitted": True,
                    "remedy": {"train.geometry.rotation_deg": 0.4, "train.geometry.translation": 2e-4},
                },
            }
        )
    )
    res = CliRunner().invoke(app, ["effects", "remedies", "--from", str(diag)])
    assert res.exit_code == 0 and "train.tactile_reference=rest" in res.output, res.output
    assert load_params(workdir / "params.yaml").train.tactile_reference == "absolute"  # listing writes nothing
    res = CliRunner().invoke(app, ["effects", "remedies", "--from", str(diag), "--apply"])
    assert res.exit_code == 0, res.output
    train = load_params(workdir / "params.yaml").train
    assert train.tactile_reference == "rest" and train.geometry.rotation_deg == 0.4
    assert train.geometry.translation == 2e-4
    diag.write_text(
        json.dumps(
            {"candidates": [], "in_hand_drift": {"fitted": True, "remedy": {"train.geometry.rotation_deg": -1.0}}}
        )
    )
    before = (workdir / "params.yaml").read_text()
    res = CliRunner().invoke(app, ["effects", "remedies", "--from", str(diag), "--apply"])
    assert res.exit_code == 2 and "rotation_deg" in res.output, res.output  # validated, nothing written
    assert (workdir / "params.yaml").read_text() == before
