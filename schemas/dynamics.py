"""Schema of artifacts/sim/dynamics.zarr: loads and motions of every simulated episode.

v2: each episode's plausibility (physics.plausibility, docs/decisions.md #50): `implausible` episodes held a grasp
wrench no grip carries or one that disagrees with their pads' load; training and evaluation leave them out
(stages/datasets.py). `implausible_reason` holds the reasons as bits in the order of attrs implausible_reasons.
"""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec, RaggedSpec, offsets_dim

PHASES = ("approach", "contact", "lift")
TASKS = ("scrape", "draw", "peel", "press", "hold")  # physics.tasks.TASKS (kept in step by a test)
PAD_FIELDS = ("k_t", "k_n", "damping", "preload", "half_gap")
IMPLAUSIBLE_REASONS = ("grip_limit", "pad_disagreement")  # physics.plausibility's checks, in their bits' order

_F = "frame"
DYNAMICS = ArtifactSpec(
    name="dynamics",
    version=2,
    description="PyBullet dynamics at the recording rate: poses, in-hand displacement, pad loads, contact manifolds",
    sizes={
        "xyz": 3,
        "pose": 7,
        "dof": 6,
        "sensor": 2,
        "marker": 63,
        "shear": 2,
        "lateral": 2,
        "pad_field": len(PAD_FIELDS),
    },
    arrays={
        "t": ArraySpec(dims=(_F,), dtype="float64", units="s", description="time since the episode start"),
        "session_time": ArraySpec(
            dims=(_F,),
            dtype="float64",
            units="s",
            description="time since the start of the session (episodes back to back)",
        ),
        "episode": ArraySpec(dims=(_F,), dtype="int32", units="index"),
        "tool": ArraySpec(dims=(_F,), dtype="int32", units="index", description="index into tools.zarr"),
        "tool_pose": ArraySpec(
            dims=(_F, "pose"), dtype="float64", units="m | quaternion xyzw", description="tool frame in the world"
        ),
        "hand_pose": ArraySpec(
            dims=(_F, "pose"), dtype="float64", units="m | quaternion xyzw", description="gripper frame G in the world"
        ),
        "target_pose": ArraySpec(
            dims=(_F, "pose"),
            dtype="float64",
            units="m | quaternion xyzw",
            description="commanded hand pose (the scripted trajectory)",
        ),
        "delta": ArraySpec(
            dims=(_F, "dof"),
            dtype="float64",
            units="m | rad",
            description="tool displacement from its rest pose in the hand, in G",
        ),
        "delta_dot": ArraySpec(dims=(_F, "dof"), dtype="float64", units="m/s | rad/s"),
        "wrench": ArraySpec(
            dims=(_F, "dof"),
            dtype="float64",
            units="N | N m",
            description="grasp wrench the tool exerts on the gripper, in G",
        ),
        "pressure": ArraySpec(
            dims=(_F, "sensor", "marker"), dtype="float32", units="N", description="normal load per marker on the gel"
        ),
        "traction": ArraySpec(
            dims=(_F, "sensor", "marker", "shear"),
            dtype="float32",
            units="N",
            description="tangential load per marker along the pad axes e1, e2",
        ),
        "slip_velocity": ArraySpec(dims=(_F, "sensor", "marker", "shear"), dtype="float32", units="m/s"),
        "phase": ArraySpec(
            dims=(_F,), dtype="int8", units="index", bounds=(0, 2), description="0 approach, 1 contact, 2 lift"
        ),
        "contact_offsets": ArraySpec(dims=(offsets_dim(_F),), dtype="int64", units="index"),
        "contact_pos_tool": ArraySpec(dims=("contact", "xyz"), dtype="float64", units="m"),
        "contact_pos_world": ArraySpec(dims=("contact", "xyz"), dtype="float64", units="m"),
        "contact_normal": ArraySpec(
            dims=("contact", "xyz"),
            dtype="float64",
            units="1",
            description="unit normal from the environment onto the tool",
        ),
        "contact_normal_force": ArraySpec(dims=("contact",), dtype="float64", units="N"),
        "contact_friction": ArraySpec(dims=("contact", "lateral"), dtype="float64", units="N"),
        "contact_friction_dir": ArraySpec(dims=("contact", "lateral", "xyz"), dtype="float64", units="1"),
        "contact_distance": ArraySpec(
            dims=("contact",), dtype="float64", units="m", description="negative when penetrating"
        ),
        "contact_hull": ArraySpec(
            dims=("contact",), dtype="int16", units="index", description="convex part of the tool"
        ),
        "contact_env": ArraySpec(dims=("contact",), dtype="int8", units="index", description="0 table, 1 cylinder"),
        # per episode
        "frame_offsets": ArraySpec(dims=(offsets_dim("episode"),), dtype="int64", units="index"),
        "episode_tool": ArraySpec(dims=("episode",), dtype="int32", units="index"),
        "episode_task": ArraySpec(
            dims=("episode",), dtype="int8", units="index", description="index into attrs task_names"
        ),
        "table_z": ArraySpec(dims=("episode",), dtype="float64", units="m"),
        "environment": ArraySpec(
            dims=("episode", "env_field"),
            dtype="float64",
            units="m",
            description="environment description, fields in attrs environment_fields",
        ),
        "pad": ArraySpec(
            dims=("episode", "pad_field"),
            dtype="float64",
            units="see attrs pad_fields",
            description="pad model of the episode: k_t, k_n (N/m), damping (N s/m), preload (N), half_gap (m)",
        ),
        "gains": ArraySpec(
            dims=("episode", "gain"),
            dtype="float64",
            units="N/m | N m/rad",
            description="Cartesian impedance: translational and rotational stiffness",
        ),
        "implausible": ArraySpec(
            dims=("episode",),
            dtype="bool",
            units="1",
            description="the grasp was one no grip holds (a jammed tool): left out of training and evaluation",
        ),
        "implausible_reason": ArraySpec(
            dims=("episode",),
            dtype="int8",
            units="index",
            bounds=(0, 2 ** len(IMPLAUSIBLE_REASONS) - 1),
            description="bit i set: reason i of attrs implausible_reasons held (0: plausible)",
        ),
        "grip_utilization": ArraySpec(
            dims=("episode",),
            dtype="float64",
            units="1",
            description="peak in-plane grasp force over the grip's friction capacity mu (2 preload - |F_normal|); "
            "above 1 the pads would slip, inf where one would have to pull",
        ),
        "pad_disagreement": ArraySpec(
            dims=("episode",),
            dtype="float64",
            units="N",
            description="peak |grasp force - the pads' spring-model force K delta| (the viscous part)",
        ),
    },
    ragged=(
        RaggedSpec(
            offsets="contact_offsets",
            over=_F,
            data=(
                "contact_pos_tool",
                "contact_pos_world",
                "contact_normal",
                "contact_normal_force",
                "contact_friction",
                "contact_friction_dir",
                "contact_distance",
                "contact_hull",
                "contact_env",
            ),
        ),
        RaggedSpec(offsets="frame_offsets", over="episode", data=("t",)),
    ),
    attrs=("phase_names", "task_names", "environment_fields", "pad_fields", "record_hz", "implausible_reasons"),
)
