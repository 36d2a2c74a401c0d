"""learning/model_dir.py: config.json written and read by one definition, round trip, format and refusals."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from learning.ensemble import network
from learning.losses import LossConfig
from learning.model_dir import CONFIG, FORMAT, WEIGHTS, Cloud, ModelConfig, ModelDirError, load_weights
from learning.pointnet2 import ContactFieldNet, NetConfig
from learning.variants import VARIANTS


def _config(**over: object) -> ModelConfig:
    """A config with every field set (what the train stage writes)."""
    variant = VARIANTS["aligned"]
    net = dataclasses.replace(variant.net_config(NetConfig()), prob_prior=0.031)
    full = ModelConfig(
        variant=variant,
        net=net,
        threshold=0.37,
        force_gain={"sim": 1.25, "real": 0.8},
        loss=variant.loss_config(LossConfig(force_unit=2.0)),
        parameters=441252,
        device="cpu",
        cloud=Cloud(512, 0.1, "rest", "matrix"),
        summary={"sim": {"from": "sim-only"}, "real": {"train_frames": 8, "best_loss": 0.123456789}},
    )
    return dataclasses.replace(full, **over)


def test_every_field_round_trips_through_the_directory(tmp_path: Path) -> None:
    config = _config()
    network = ContactFieldNet(config.net)
    config.write(tmp_path, network)
    assert ModelConfig.read(tmp_path) == config  # every field, nested configs included
    assert (tmp_path / CONFIG).read_text() == config.text()
    state = load_weights(tmp_path)
    assert all(torch.equal(state[k], v) for k, v in network.state_dict().items())
    assert (tmp_path / WEIGHTS).is_file()


def test_the_fields_are_exactly_the_keys_written(tmp_path: Path) -> None:
    config = _config(members=2)  # an ensemble's: every optional field set
    config.write(tmp_path, network(config.net, 2))
    doc = json.loads((tmp_path / CONFIG).read_text())
    assert FORMAT == 1 and "format" not in doc  # format 1 is written without the key: its bytes predate it
    assert sorted(doc) == sorted(f.name for f in dataclasses.fields(ModelConfig))
    assert sorted(doc["cloud"]) == sorted(f.name for f in dataclasses.fields(Cloud))
    assert doc == config.document()


def test_a_new_field_is_one_edit(tmp_path: Path) -> None:
    """A field added to the class (here by a subclass) is written, read and refused when unknown with no other edit."""
    extended = dataclasses.make_dataclass(
        "Extended", [("epochs", int | None, dataclasses.field(default=None))], bases=(ModelConfig,), frozen=True
    )
    base = _config()
    config = extended(**{f.name: getattr(base, f.name) for f in dataclasses.fields(ModelConfig)}, epochs=3)
    config.write(tmp_path, ContactFieldNet(config.net))
    assert json.loads((tmp_path / CONFIG).read_text())["epochs"] == 3
    assert extended.read(tmp_path) == config
    with pytest.raises(ModelDirError, match="config.json: epochs: expected only the keys"):
        ModelConfig.read(tmp_path)  # this version's reader refuses what it does not know


def test_the_layout_is_the_train_stages(tmp_path: Path) -> None:
    """The bytes the train stage wrote before this module: json.dumps(indent=2, sort_keys=True) and a newline."""
    config = _config()
    want = {
        "variant": dataclasses.asdict(config.variant),
        "net": dataclasses.asdict(config.net),
        "loss": dataclasses.asdict(config.loss),
        "parameters": 441252,
        "device": "cpu",
        "threshold": 0.37,
        "force_gain": {"sim": 1.25, "real": 0.8},
        "cloud": {"env_points": 512, "env_radius": 0.1, "tactile_reference": "rest", "tactile_calibration": "matrix"},
        "summary": {"sim": {"from": "sim-only"}, "real": {"train_frames": 8, "best_loss": 0.123456789}},
    }
    assert config.text() == json.dumps(want, indent=2, sort_keys=True, default=str) + "\n"


def _write_doc(tmp_path: Path, edit) -> Path:
    doc = _config().document()
    edit(doc)
    (tmp_path / CONFIG).write_text(json.dumps(doc))
    return tmp_path


def test_an_older_model_without_the_optional_keys_reads_and_keeps_its_keys(tmp_path: Path) -> None:
    def old(doc: dict) -> None:
        for k in ("loss", "parameters", "device", "summary"):
            doc.pop(k)
        doc["cloud"].pop("tactile_reference")
        doc["cloud"].pop("tactile_calibration")

    config = ModelConfig.read(_write_doc(tmp_path, old))
    assert config.loss is None and config.cloud == Cloud(512, 0.1) and config.tactile_reference == "absolute"
    assert config.tactile_calibration == "scalar"  # what every model before the key saw
    assert config.document() == json.loads((tmp_path / CONFIG).read_text())  # nothing added on the way
    no_cloud = ModelConfig.read(_write_doc(tmp_path, lambda d: d.pop("cloud")))
    assert no_cloud.cloud is None and no_cloud.tactile_reference == "absolute"


def test_a_missing_format_is_1_and_an_unknown_one_is_refused(tmp_path: Path) -> None:
    assert ModelConfig.read(_write_doc(tmp_path, lambda d: d.update(format=1))) == _config()
    for bad in (2, "1", None, True):
        with pytest.raises(ModelDirError, match=r"config.json: format: expected one of \[1\] \(none: 1\), found"):
            ModelConfig.read(_write_doc(tmp_path, lambda d, bad=bad: d.update(format=bad)))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.pop("net"), "config.json: net: expected the keys ['variant', 'net', 'threshold', 'force_gain']"),
        (lambda d: d.update(extra=1), "config.json: extra: expected only the keys"),
        (lambda d: d["net"].pop("normalize_xyz"), "config.json: net: expected the fields"),
        (lambda d: d["loss"].update(gama=1), "config.json: loss: expected the fields"),
        (
            lambda d: d["cloud"].update(tactile_reference="first"),
            "config.json: cloud.tactile_reference: expected 'absolute' or 'rest', found 'first'",
        ),
        (
            lambda d: d["cloud"].update(tactile_calibration="per-pad"),
            "config.json: cloud.tactile_calibration: expected 'scalar' or 'matrix', found 'per-pad'",
        ),
        (lambda d: d["variant"].update(tactile="grid"), "config.json: variant.tactile: expected 'cloud'"),
        (lambda d: d["variant"].update(name="semantic"), "config.json: variant.name"),
        (lambda d: d["net"].update(tactile_2d=True), "config.json: net.tactile_2d: expected False"),
        (lambda d: d.update(force_gain=[1.0]), "config.json: force_gain: expected a mapping"),
    ],
)
def test_another_layout_is_refused_naming_key_expected_and_found(tmp_path: Path, edit, message: str) -> None:
    with pytest.raises(ModelDirError) as err:
        ModelConfig.read(_write_doc(tmp_path, edit))
    assert message in str(err.value)


def test_a_directory_without_config_or_json_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ModelDirError, match="config.json: expected a file in the model directory"):
        ModelConfig.read(tmp_path)
    (tmp_path / CONFIG).write_text("{")
    with pytest.raises(ModelDirError, match="config.json: expected JSON, found invalid"):
        ModelConfig.read(tmp_path)
    (tmp_path / CONFIG).write_text("[]")
    with pytest.raises(ModelDirError, match="config.json: expected a JSON object, found list"):
        ModelConfig.read(tmp_path)


def test_the_decision_threshold_of_a_model() -> None:
    assert _config(threshold=0.37).decision_threshold == (0.37, True)
    no_prob = VARIANTS["no-prob"]
    assert _config(variant=no_prob, threshold=0.37).decision_threshold == (None, False)  # decided by the variant
    assert _config(variant=no_prob, threshold=None).decision_threshold == (None, False)
    assert _config(threshold=None).decision_threshold == (0.5, False)  # uncalibrated: the paper's 0.5


@pytest.mark.parametrize("bad", [0.0, 1.0, 1.5, -0.1, "0.4", True])
def test_a_threshold_outside_0_1_is_refused(tmp_path: Path, bad: object) -> None:
    with pytest.raises(ModelDirError, match=r"config.json: threshold must be a number in \(0, 1\) or null, found"):
        ModelConfig.read(_write_doc(tmp_path, lambda d: d.update(threshold=bad)))


@pytest.mark.parametrize("members", [1, 0, 2.0, True, "2"])
def test_a_member_count_other_than_an_integer_above_one_is_refused(tmp_path: Path, members: object) -> None:
    _config().write(tmp_path, ContactFieldNet(_config().net))
    doc = json.loads((tmp_path / CONFIG).read_text())
    (tmp_path / CONFIG).write_text(json.dumps({**doc, "members": members}))
    with pytest.raises(ModelDirError, match=r"config.json: members: expected an integer >= 2 or no key"):
        ModelConfig.read(tmp_path)
