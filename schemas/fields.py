"""Schema of artifacts/fields/{sim,measured}.zarr: the SCField export, a model's dense contact field per frame and
tool point with the semantic field's part probabilities (stage fields; docs/fields-format.md)."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

_F, _P = "frame", "point"
#: per-episode arrays: a dimension of its own, not "episode" (the per-frame `episode` array would clash in xarray)
_E = "exported_episode"


def _spec(name: str, side: str) -> ArtifactSpec:
    return ArtifactSpec(
        name=name,
        version=1,
        description=f"The contact field of every exported {side} frame and tool point (stage fields)",
        arrays={
            "frame": ArraySpec(
                dims=(_F,),
                dtype="int64",
                units="index",
                description=f"the frame's index in the {side} source (xarray's index of `frame`)",
            ),
            "episode": ArraySpec(dims=(_F,), dtype="int64", units="index", description="the frame's source episode"),
            "frame_in_episode": ArraySpec(dims=(_F,), dtype="int64", units="index"),
            "time": ArraySpec(
                dims=(_F,),
                dtype="float64",
                units="s",
                finite=True,
                description="the source's `t` (sim: since the episode start; measured: the session's)",
            ),
            "tool": ArraySpec(
                dims=(_F,),
                dtype="int64",
                units="index",
                description="the source's tool index (sim: tools.zarr; measured: measured.zarr)",
            ),
            "xyz_world": ArraySpec(dims=(_F, _P, "xyz"), dtype="float32", units="m", finite=True),
            "xyz_tool": ArraySpec(dims=(_F, _P, "xyz"), dtype="float32", units="m", finite=True),
            "part_prob": ArraySpec(
                dims=(_F, _P, "part"),
                dtype="float32",
                units="1",
                bounds=(0.0, 1.0),
                finite=True,
                description="over attrs part_names (the semantic stage's)",
            ),
            "contact_prob": ArraySpec(dims=(_F, _P), dtype="float32", units="1", bounds=(0.0, 1.0), finite=True),
            "contact": ArraySpec(
                dims=(_F, _P),
                dtype="bool",
                units="1",
                description="contact_prob >= attrs threshold (the model's calibrated decision)",
            ),
            "force": ArraySpec(
                dims=(_F, _P, "xyz"),
                dtype="float32",
                units="N",
                finite=True,
                description="contact force on the tool point, world frame",
            ),
            "episode_id": ArraySpec(dims=(_E,), dtype="int64", units="index", description="each exported episode"),
            "episode_start": ArraySpec(
                dims=(_E,), dtype="int64", units="index", description="its first row along `frame` of this export"
            ),
            "episode_stop": ArraySpec(dims=(_E,), dtype="int64", units="index", description="one past its last row"),
        },
        sizes={"xyz": 3},
        attrs=("part_names", "variant", "threshold", "calibrated", "source"),
    )


SIM_FIELDS = _spec("fields_sim", "sim test-split")
MEASURED_FIELDS = _spec("fields_measured", "measured")
