"""A contact-field model directory (`artifacts/models/<variant>/`): weights.pt and config.json, written and read here
only: the train stage writes it (`ModelConfig.write`); evaluate, fields, the next variant's training and
`scf predict` read it (`ModelConfig.read`, `load_weights`).

config.json, format 1: the fields of `ModelConfig`, one top-level key each: `variant` (learning/variants.py, field for
field), `net` (NetConfig), `threshold` (the decision threshold the probabilities are cut at, null without a
probability head: 0.5 where the calibrated one is folded into the head, `train.fold_threshold`, each stage's
summary then holding the one chosen as `chosen_threshold`), `force_gain` (the gain folded into the force head after
each training stage), `loss` (LossConfig), `parameters`, `device`, `cloud` (how the input clouds are built:
env_points, env_radius, tactile_reference, tactile_calibration), `summary` (per training stage; an ensemble's member
m > 0 under `sim@m`, `real@m`) and `members` (an ensemble's member count, learning/ensemble.py; no key: one
network). The first four are required; the others are read where present (a model written before a key existed lacks
it). Written as `json.dumps(indent=2, sort_keys=True, default=str)` and a newline.

The format is versioned by a top-level `format` key, and a file without one is format 1: every model so far, so
format 1 is written without the key and its bytes stay as they were; a later layout writes `format`. `read`
refuses a format it does not know, and a key it does not know, with one error naming the key, the expected and the
found value. docs/predict.md is the user's view.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from learning.losses import LossConfig
from learning.metrics import THRESHOLD
from learning.pointnet2 import NetConfig, SAConfig
from learning.samples import TactileReference
from learning.train import load_checkpoint, save_checkpoint
from learning.variants import VARIANTS, Variant
from physics.calibration import TactileCalibration

#: the layout `write` writes and the only one `read` knows (a file without `format` is 1)
FORMAT = 1
FORMATS = (1,)
CONFIG = "config.json"
WEIGHTS = "weights.pt"


class ModelDirError(ValueError):
    """A model directory of another layout or version; the message names the key, the expected and the found value."""


@dataclass(frozen=True)
class Cloud:
    """How a model's input clouds are built around the tool, so a model directory alone can be run (scf predict)."""

    env_points: int
    env_radius: float
    tactile_reference: TactileReference | None = None  # None: a model written before the key, which saw absolute fields
    tactile_calibration: TactileCalibration | None = None  # None: a model written before the key: the scalar


@dataclass(frozen=True)
class ModelConfig:
    """config.json of a model directory; a field here is a key there (optional ones, default None, left out unset)."""

    variant: Variant
    net: NetConfig
    threshold: float | None  # the calibrated decision threshold; None without a probability head
    force_gain: Mapping[str, float]
    loss: LossConfig | None = None
    parameters: int | None = None
    device: str | None = None
    cloud: Cloud | None = None
    summary: Mapping[str, Mapping[str, Any]] | None = None
    members: int | None = None  # an ensemble's member count (learning/ensemble.py); None: one network

    @property
    def decision_threshold(self) -> tuple[float | None, bool]:
        """(threshold, calibrated) for `f1_cal` and the decisions: the threshold chosen on training frames; None for
        a model without a probability head (whatever the file says); 0.5 with calibrated False when the file has
        none (a model trained before calibration)."""
        if not self.variant.use_prob:
            return None, False
        return (THRESHOLD, False) if self.threshold is None else (float(self.threshold), True)

    @property
    def tactile_reference(self) -> TactileReference:
        """The tactile reference the model was trained with (absolute for a model written before the key)."""
        return (self.cloud.tactile_reference if self.cloud else None) or "absolute"

    @property
    def tactile_calibration(self) -> TactileCalibration:
        """How the rig's markers reached the model in training (the scalar for a model written before the key)."""
        return (self.cloud.tactile_calibration if self.cloud else None) or "scalar"

    def document(self) -> dict[str, Any]:
        """config.json's content, as JSON reads it back."""
        return json.loads(self.text())

    def text(self) -> str:
        """config.json's bytes."""
        doc = _unset_left_out(self)
        if FORMAT != 1:  # format 1 predates the key (see the module's docstring)
            doc["format"] = FORMAT
        return json.dumps(doc, indent=2, sort_keys=True, default=str) + "\n"

    def write(self, directory: Path, network: nn.Module) -> None:
        """The model directory: the network's weights (on the CPU) and this config."""
        save_checkpoint(network.cpu(), directory / WEIGHTS)
        (directory / CONFIG).write_text(self.text())

    @classmethod
    def read(cls, directory: str | Path) -> ModelConfig:
        """The config of a model directory, checked against this version's variants and network."""
        path = Path(directory) / CONFIG
        if not path.is_file():
            raise ModelDirError(f"{CONFIG}: expected a file in the model directory {directory}, found none")
        try:
            doc = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError) as exc:
            raise ModelDirError(f"{CONFIG}: expected JSON, found invalid ({str(exc)[:120]})") from None
        return cls.from_document(doc)

    @classmethod
    def from_document(cls, doc: Any) -> ModelConfig:
        if not isinstance(doc, dict):
            raise ModelDirError(f"{CONFIG}: expected a JSON object, found {type(doc).__name__}")
        doc = dict(doc)
        fmt = doc.pop("format", 1)
        if fmt not in FORMATS or isinstance(fmt, bool):
            raise ModelDirError(
                f"{CONFIG}: format: expected one of {list(FORMATS)} (none: 1), found {fmt!r} "
                "(a model of another version)"
            )
        fields = [f.name for f in dataclasses.fields(cls)]
        required = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
        missing, unknown = [k for k in required if k not in doc], sorted(set(doc) - set(fields))
        if missing:
            raise ModelDirError(
                f"{CONFIG}: {missing[0]}: expected the keys {required}, found {sorted(doc)} "
                "(a model of another version)"
            )
        if unknown:
            raise ModelDirError(
                f"{CONFIG}: {unknown[0]}: expected only the keys {fields}, found {sorted(doc)} "
                "(a model of another version)"
            )
        variant, net = _variant(doc["variant"]), _net_config(doc["net"])
        if net != variant.net_config(net):
            raise ModelDirError(
                f"{CONFIG}: net.tactile_2d: expected {variant.tactile_2d} for {variant.name!r}, found {net.tactile_2d}"
            )
        t = doc["threshold"]
        if (
            variant.use_prob
            and t is not None
            and (isinstance(t, bool) or not isinstance(t, (int, float)) or not 0.0 < float(t) < 1.0)
        ):
            raise ModelDirError(f"{CONFIG}: threshold must be a number in (0, 1) or null, found {t!r}")
        for key in ("force_gain", "summary"):
            if doc.get(key) is not None and not isinstance(doc[key], dict):
                raise ModelDirError(f"{CONFIG}: {key}: expected a mapping, found {type(doc[key]).__name__}")
        k = doc.get("members")
        if k is not None and (isinstance(k, bool) or not isinstance(k, int) or k < 2):
            raise ModelDirError(f"{CONFIG}: members: expected an integer >= 2 or no key (one network), found {k!r}")
        cloud = _fields(Cloud, doc["cloud"], "cloud") if doc.get("cloud") is not None else None
        if cloud is not None and cloud.tactile_reference not in (None, "absolute", "rest"):
            raise ModelDirError(
                f"{CONFIG}: cloud.tactile_reference: expected 'absolute' or 'rest', found {cloud.tactile_reference!r}"
            )
        if cloud is not None and cloud.tactile_calibration not in (None, "scalar", "matrix"):
            raise ModelDirError(
                f"{CONFIG}: cloud.tactile_calibration: expected 'scalar' or 'matrix', "
                f"found {cloud.tactile_calibration!r}"
            )
        loss = _fields(LossConfig, doc["loss"], "loss") if doc.get("loss") is not None else None
        # a field JSON holds as it is needs no line here: a new one is one edit, in the class
        return cls(**{**doc, "variant": variant, "net": net, "loss": loss, "cloud": cloud})


def summary_key(stage: str, member: int) -> str:
    """config.json's `summary` key of a training stage ("sim", "real") of ensemble member `member` (0: no suffix)."""
    return stage if member == 0 else f"{stage}@{member}"


def chosen_thresholds(config: ModelConfig) -> tuple[float, ...]:
    """Each member's threshold as its last calibrated stage chose it on its calibration episodes (the summary's
    `chosen_threshold`, the real stage's over the sim stage's), member 0 first: what a folded head holds as a logit
    offset behind its 0.5. Empty where the summary records none (a model trained before the key)."""
    out = []
    for m in range(config.members or 1):
        for stage in ("real", "sim"):
            t = ((config.summary or {}).get(summary_key(stage, m)) or {}).get("chosen_threshold")
            if t is not None:
                out.append(float(t))
                break
    return tuple(out)


def load_weights(directory: str | Path) -> dict[str, torch.Tensor]:
    """The state_dict of a model directory (weights only: no pickled code runs)."""
    return load_checkpoint(Path(directory) / WEIGHTS)


def _unset_left_out(obj: Any) -> dict[str, Any]:
    """dataclasses.asdict, leaving out the optional fields (default None) that are None: the file's keys as read."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if v is not None or f.default is not None:
            nested = _unset_left_out if isinstance(v, Cloud) else dataclasses.asdict
            out[f.name] = nested(v) if dataclasses.is_dataclass(v) else v
    return out


def _check_fields(cls: type, doc: Any, key: str) -> None:
    """A mapping with every required field of cls and none unknown (else a model of another version)."""
    if not isinstance(doc, dict):
        raise ModelDirError(f"{CONFIG}: {key}: expected a mapping of {cls.__name__} fields, found {type(doc).__name__}")
    names = [f.name for f in dataclasses.fields(cls)]
    optional = {f.name for f in dataclasses.fields(cls) if f.default is None}
    missing, unknown = sorted(set(names) - set(doc) - optional), sorted(set(doc) - set(names))
    if missing or unknown:
        raise ModelDirError(
            f"{CONFIG}: {key}: expected the fields {names}, found missing {missing}, unknown {unknown} "
            "(a model of another version)"
        )


def _fields(cls: type, doc: Any, key: str) -> Any:
    _check_fields(cls, doc, key)
    try:
        return cls(**doc)
    except (TypeError, ValueError) as exc:
        raise ModelDirError(f"{CONFIG}: {key}: expected valid {cls.__name__} values, found {exc}") from None


def _net_config(net: Any) -> NetConfig:
    """NetConfig from config.json's `net`: every field present, none unknown (else a model of another version)."""
    _check_fields(NetConfig, net, "net")
    try:
        values = {
            k: SAConfig(**{**v, "mlp": tuple(v["mlp"])})
            if k in ("sa1", "sa2")
            else tuple(v)
            if isinstance(v, list)
            else v
            for k, v in net.items()
        }
        return NetConfig(**values)
    except (TypeError, ValueError, KeyError) as exc:
        raise ModelDirError(f"{CONFIG}: net: expected valid NetConfig values, found {exc}") from None


def _variant(doc: Any) -> Variant:
    """The variant config.json names, which must be this version's variant of that name field for field."""
    name = doc.get("name") if isinstance(doc, dict) else None
    if name not in VARIANTS:
        raise ModelDirError(f"{CONFIG}: variant.name: expected one of {sorted(VARIANTS)}, found {name!r}")
    want = dataclasses.asdict(VARIANTS[name])
    if doc != want:
        diff = sorted(k for k in set(want) | set(doc) if want.get(k, "<missing>") != doc.get(k, "<missing>"))
        k = diff[0]
        raise ModelDirError(
            f"{CONFIG}: variant.{k}: expected {want.get(k, '<missing>')!r} for {name!r}, found "
            f"{doc.get(k, '<missing>')!r} (a model of another version)"
        )
    return VARIANTS[name]
