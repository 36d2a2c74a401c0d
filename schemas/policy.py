"""Schema of artifacts/policy/demos.zarr: the scripted expert's closed-loop demonstrations, recorded in the
measurement world through its rig (stage demos; docs/policy.md).

Three row dimensions: `frame` (the rig's stream at the scene's record_hz: what the contact-field model reads),
`step` (the control steps: the commanded pose each observed and the expert's action) and `demo` (per trial:
the initial state, the tool's scan, the outcome). A demo's rows are [frame_start, frame_stop) and
[step_start, step_stop); `step_frame` indexes `frame` globally.
"""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

_F, _S, _D = "frame", "step", "demo"

#: the policy's observation variants (learning.policy.features defines their channels); train-policy@<variant>
POLICY_VARIANTS: tuple[str, ...] = (
    "scfields",
    "vision-only",
    "raw-tactile",
    "sim-only-cf",
    "real-only-cf",
    "no-force",
    "oracle-cf",
)
#: the contact-field models (train@<model>) the policy variants read (learning.policy.features says which)
POLICY_FIELD_MODELS: tuple[str, ...] = ("aligned", "sim-only", "real-only")

DEMOS = ArtifactSpec(
    name="policy_demos",
    version=1,
    description="closed-loop expert demonstrations in the measurement world: rig stream, commands, actions, outcomes",
    arrays={
        "t": ArraySpec(dims=(_F,), dtype="float64", units="s", finite=True, description="since the trial's start"),
        "hand_pose": ArraySpec(
            dims=(_F, "pose"),
            dtype="float64",
            units="m|1",
            finite=True,
            description="G in W from the joints: xyz + quaternion xyzw",
        ),
        "tool_pose": ArraySpec(
            dims=(_F, "pose"),
            dtype="float64",
            units="m|1",
            finite=True,
            description="the tool pose as the rig recorded it (its pose error and slip)",
        ),
        "markers": ArraySpec(
            dims=(_F, "pad", "marker", "xyz"),
            dtype="float32",
            units="m",
            finite=True,
            description="the world camera's marker field as reported at the frame",
        ),
        "true_tool_pose": ArraySpec(
            dims=(_F, "pose"),
            dtype="float64",
            units="m|1",
            finite=True,
            description="privileged: the tool's true pose (oracle, metrics)",
        ),
        "true_force": ArraySpec(
            dims=(_F, "xyz"),
            dtype="float64",
            units="N",
            finite=True,
            description="privileged: the table's total contact force on the tool, W",
        ),
        "step_frame": ArraySpec(dims=(_S,), dtype="int64", units="index", description="the step's newest frame"),
        "command_pose": ArraySpec(
            dims=(_S, "pose"),
            dtype="float64",
            units="m|1",
            finite=True,
            description="the commanded G the step observed",
        ),
        "action": ArraySpec(
            dims=(_S, "action"),
            dtype="float64",
            units="m|rad",
            finite=True,
            description="the expert's delta of the commanded G: world translation, world rotation vector",
        ),
        "frame_start": ArraySpec(dims=(_D,), dtype="int64", units="index"),
        "frame_stop": ArraySpec(dims=(_D,), dtype="int64", units="index"),
        "step_start": ArraySpec(dims=(_D,), dtype="int64", units="index"),
        "step_stop": ArraySpec(dims=(_D,), dtype="int64", units="index"),
        "tool": ArraySpec(dims=(_D,), dtype="int64", units="index", description="index into tools.zarr"),
        "table_z": ArraySpec(dims=(_D,), dtype="float64", units="m", finite=True, description="privileged: true"),
        "table_observed": ArraySpec(
            dims=(_D,),
            dtype="float64",
            units="m",
            finite=True,
            description="the rig's one measurement of the table height",
        ),
        "grasp_half_gap": ArraySpec(dims=(_D,), dtype="float64", units="m", finite=True),
        "scan_points": ArraySpec(
            dims=(_D, "point", "xyz"),
            dtype="float32",
            units="m",
            finite=True,
            description="the tool as the rig scanned it (tool frame, the scan's noise)",
        ),
        "scan_part": ArraySpec(
            dims=(_D, "point"),
            dtype="int8",
            units="index",
            description="privileged: the true part of each scanned point (physics.tools.PART_NAMES)",
        ),
        "success": ArraySpec(dims=(_D,), dtype="bool", units="1"),
        "reached": ArraySpec(dims=(_D,), dtype="bool", units="1"),
        "slipped": ArraySpec(dims=(_D,), dtype="bool", units="1"),
        "contact_share": ArraySpec(dims=(_D,), dtype="float64", units="1", bounds=(0.0, 1.0)),
        "eff": ArraySpec(dims=(_D,), dtype="float64", units="1", bounds=(0.0, 1.0)),
        "blade_width": ArraySpec(dims=(_D,), dtype="float64", units="m", finite=True),
    },
    sizes={"pose": 7, "action": 6, "xyz": 3},
    attrs=("task", "world", "control_hz", "record_hz", "seen_tools", "expert_success"),
)

#: the tasks a task demonstration may be of (policy.tasks beyond scraping, whose demos are DEMOS)
TASK_DEMO_TASKS: tuple[str, ...] = ("draw", "peel")
_RECORD = (
    "t",
    "hand_pose",
    "tool_pose",
    "markers",
    "true_tool_pose",
    "step_frame",
    "command_pose",
    "action",
    "frame_start",
    "frame_stop",
    "step_start",
    "step_stop",
    "tool",
    "table_z",
    "table_observed",
    "grasp_half_gap",
    "scan_points",
    "scan_part",
    "success",
    "slipped",
)

TASK_DEMOS = ArtifactSpec(
    name="policy_task_demos",
    version=1,
    description=(
        "closed-loop expert demonstrations of drawing and peeling in the measurement world, as DEMOS records "
        "scraping's; each demo's outcome columns of the other task are 0 (docs/policy.md)"
    ),
    arrays={
        **{k: DEMOS.arrays[k] for k in _RECORD},
        "true_force": ArraySpec(
            dims=(_F, "xyz"),
            dtype="float64",
            units="N",
            finite=True,
            description="privileged: the task surface's total contact force on the tool, W (draw: the table's; "
            "peel: the carrot's)",
        ),
        "task": ArraySpec(dims=(_D,), dtype="int8", units="index", description="index into TASK_DEMO_TASKS"),
        "snapped": ArraySpec(dims=(_D,), dtype="bool", units="1", description="draw: the crayon snapped"),
        "consistency": ArraySpec(
            dims=(_D,), dtype="float64", units="1", bounds=(0.0, 1.0), description="draw: share of the cross traced"
        ),
        "cross": ArraySpec(
            dims=(_D, "arm", "end", "xy"),
            dtype="float64",
            units="m",
            finite=True,
            description="draw: per arm of the cross its start and end, world xy",
        ),
        "contact": ArraySpec(dims=(_D,), dtype="bool", units="1", description="peel: the blade touched the carrot"),
        "cut_in": ArraySpec(dims=(_D,), dtype="bool", units="1", description="peel: a sustained loaded contact"),
        "peel_length": ArraySpec(
            dims=(_D,),
            dtype="float64",
            units="m",
            finite=True,
            description="peel: path along the carrot's axis with the blade loaded",
        ),
        "carrot": ArraySpec(
            dims=(_D, "carrot_param"),
            dtype="float64",
            units="m|1",
            finite=True,
            description="peel, privileged: thick end xy, axis xy, length, radius, taper",
        ),
        "carrot_points": ArraySpec(
            dims=(_D, "carrot_point", "xyz"),
            dtype="float32",
            units="m",
            finite=True,
            description="peel: the carrot's upper surface as the rig scanned it, W",
        ),
    },
    sizes={"pose": 7, "action": 6, "xyz": 3, "arm": 2, "end": 2, "xy": 2, "carrot_param": 7},
    attrs=("tasks", "world", "control_hz", "record_hz", "seen_tools", "expert_success"),
)
