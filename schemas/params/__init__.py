"""The whole params.yaml: `seed` plus one section per stage, each section in its own module.

Bounds are physical or practical limits; a value outside them is rejected with the key path and the
allowed range (pipeline.params formats the message). Keeping each section in its own module lets a
stage depend (in dvc.yaml) on its own section's code only.
"""

from __future__ import annotations

from pydantic import Field

from schemas.base import StrictModel
from schemas.params.crayon_side import CrayonSideParams
from schemas.params.diagnose import DiagnoseParams
from schemas.params.evaluate import EvaluateParams
from schemas.params.fields import FieldsParams
from schemas.params.labels import LabelForceParams, LabelProbParams
from schemas.params.measure import MeasureParams
from schemas.params.policy import PolicyParams
from schemas.params.real import CalibrateParams, LabelRealParams
from schemas.params.replay import ReplayParams
from schemas.params.scene import EpisodesParams, SceneParams
from schemas.params.semantic import SemanticParams
from schemas.params.sensor import SensorParams
from schemas.params.tools import ToolsParams
from schemas.params.train import TrainParams


class Params(StrictModel):
    seed: int = Field(0, ge=0, le=2**31 - 1, description="global seed; every item derives its own from it")
    tools: ToolsParams = ToolsParams()
    scene: SceneParams = SceneParams()
    episodes: EpisodesParams = EpisodesParams()
    sensor: SensorParams = SensorParams()
    label_prob: LabelProbParams = LabelProbParams()
    label_force: LabelForceParams = LabelForceParams()
    measure: MeasureParams = MeasureParams()
    calibrate: CalibrateParams = CalibrateParams()
    label_real: LabelRealParams = LabelRealParams()
    train: TrainParams = TrainParams()
    evaluate: EvaluateParams = EvaluateParams()
    replay: ReplayParams = ReplayParams()
    diagnose: DiagnoseParams = DiagnoseParams()
    semantic: SemanticParams = SemanticParams()
    fields: FieldsParams = FieldsParams()
    crayon_side: CrayonSideParams = CrayonSideParams()
    policy: PolicyParams = PolicyParams()
