"""The policy's observation: one point cloud and one low-dimensional vector per control step, and the observation
variants, which differ only in the per-point channels (the network, the demos and the schedule are shared).

The cloud of every variant has the same points in the same order — the tool's scanned points placed at the pose
the rig records, the task's surface (a patch of the table at its measured height under the tool; on peeling the
rig's scan of the carrot's upper surface, the same points at every step of a trial) and the pads' markers at the
joints' hand pose — and the same first channels (a one-hot of the point's kind). What follows is the
variant's: the contact field (force ‖ probability, from the named contact-field model, or the world's truth
for `oracle-cf`), the part probabilities (every variant: GenDP's semantic field), and for `raw-tactile` the
marker field itself at the marker points. The low-dimensional vector is what the rig's joints and its one
table measurement give: the hand's and the commanded pose and the table height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics.pads import MARKERS, PADS, PadModel
from schemas.policy import POLICY_FIELD_MODELS as FIELD_MODELS
from schemas.policy import POLICY_VARIANTS as VARIANT_NAMES

#: channel groups and their widths; `kind` (tool, surface: the table or the carrot, marker) leads every variant's cloud
CHANNELS: dict[str, int] = {"kind": 3, "force": 3, "prob": 1, "parts": 3, "markers": 3}
TABLE_GRID = 6  # table points per side of the patch under the tool
TABLE_HALF = 0.05  # m, half the patch's side


@dataclass(frozen=True)
class PolicyVariant:
    name: str
    field: str | None  # the contact-field model (train@<field>), "oracle" for the world's truth, None for none
    channels: tuple[str, ...]  # after `kind`

    @property
    def width(self) -> int:
        return sum(CHANNELS[c] for c in ("kind", *self.channels))


POLICY_VARIANTS: dict[str, PolicyVariant] = {
    v.name: v
    for v in (
        PolicyVariant("scfields", "aligned", ("force", "prob", "parts")),
        PolicyVariant("vision-only", None, ("parts",)),
        PolicyVariant("raw-tactile", None, ("parts", "markers")),
        PolicyVariant("sim-only-cf", "sim-only", ("force", "prob", "parts")),
        PolicyVariant("real-only-cf", "real-only", ("force", "prob", "parts")),
        PolicyVariant("no-force", "aligned", ("prob", "parts")),
        PolicyVariant("oracle-cf", "oracle", ("force", "prob", "parts")),
    )
}
# the registry's names and the models it declares the policy stages read (schemas) agree with the channels here
if tuple(POLICY_VARIANTS) != VARIANT_NAMES:
    raise RuntimeError(f"policy variants {tuple(POLICY_VARIANTS)} differ from schemas.policy's {VARIANT_NAMES}")
if {v.field for v in POLICY_VARIANTS.values()} - {None, "oracle"} != set(FIELD_MODELS):
    raise RuntimeError(f"the policy variants' contact-field models differ from schemas.policy's {FIELD_MODELS}")
LOW_DIM = 7 + 7 + 1  # hand pose, command pose, measured table height


@dataclass(frozen=True, eq=False)
class StepView:
    """What one control step's observation gives the cloud, before the variant's channels."""

    tool_points: np.ndarray  # (P, 3) W: the scan placed at the recorded tool pose
    parts: np.ndarray  # (P, 3) part probabilities over the tool's parts (a scraper's handle, blade, edge)
    table_z: float  # the rig's measurement
    hand_pose: np.ndarray  # (7,)
    command_pose: np.ndarray  # (7,)
    markers: np.ndarray  # (2, 63, 3) the newest marker field (calibrated scale)
    half_gap: float
    prob: np.ndarray | None = None  # (P,) the contact field, when the variant has one
    force: np.ndarray | None = None  # (P, 3) N, W
    carrot_points: np.ndarray | None = None  # (C, 3) W: the rig's scan of the carrot on peeling; else the table


def table_patch(centre_xy: np.ndarray, table_z: float) -> np.ndarray:
    """(TABLE_GRID², 3) a grid of the measured table plane centred under the tool."""
    g = np.linspace(-TABLE_HALF, TABLE_HALF, TABLE_GRID)
    xy = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2) + centre_xy
    return np.column_stack([xy, np.full(len(xy), table_z)])


def cloud(variant: PolicyVariant, v: StepView) -> np.ndarray:
    """(N, 3 + width) the step's point cloud with the variant's channels; every variant has the same N and xyz."""
    markers_world = PadModel.nominal(1.0, 1.0, v.half_gap).marker_positions_world(v.hand_pose).reshape(-1, 3)
    # the surface the tool works on: peeling's carrot as the rig scanned it (all of it: a fixed count in a fixed
    # place for the trial), else the table under the tool
    table = (
        table_patch(v.tool_points[:, :2].mean(axis=0), v.table_z)
        if v.carrot_points is None
        else np.asarray(v.carrot_points, dtype=np.float64)
    )
    n_tool, n_table, n_marker = len(v.tool_points), len(table), PADS * MARKERS
    xyz = np.concatenate([v.tool_points, table, markers_world])
    kind = np.zeros((len(xyz), 3))
    kind[:n_tool, 0], kind[n_tool : n_tool + n_table, 1], kind[n_tool + n_table :, 2] = 1.0, 1.0, 1.0
    cols = [xyz, kind]
    for c in variant.channels:
        if c in ("force", "prob"):
            values = v.force if c == "force" else v.prob
            if values is None:
                raise ValueError(f"variant {variant.name}: channel {c!r} needs the step's contact field")
            per_tool = np.asarray(values, dtype=np.float64).reshape(n_tool, -1)
            cols.append(np.concatenate([per_tool, np.zeros((n_table + n_marker, per_tool.shape[1]))]))
        elif c == "parts":
            cols.append(np.concatenate([v.parts, np.zeros((n_table + n_marker, v.parts.shape[1]))]))
        elif c == "markers":  # the marker field at its markers, nothing elsewhere
            cols.append(np.concatenate([np.zeros((n_tool + n_table, 3)), v.markers.reshape(-1, 3)]))
    return np.concatenate(cols, axis=1)


def channel_columns(variant: PolicyVariant, name: str) -> slice:
    """The columns of channel group `name` (`xyz`, `kind` or one of the variant's channels) in its cloud."""
    groups = [("xyz", 3), ("kind", CHANNELS["kind"]), *((c, CHANNELS[c]) for c in variant.channels)]
    start = 0
    for group, width in groups:
        if group == name:
            return slice(start, start + width)
        start += width
    raise ValueError(f"variant {variant.name}: channel: expected one of {[g for g, _ in groups]}, found {name!r}")


def low_dim(v: StepView) -> np.ndarray:
    return np.concatenate([v.hand_pose, v.command_pose, [v.table_z]])
