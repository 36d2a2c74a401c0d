"""Stage `tools`: procedural tool instances → artifacts/tools.zarr."""

from __future__ import annotations

import numpy as np

from physics.tools import (
    CATEGORIES,
    CATEGORY_PARTS,
    PART_NAMES,
    ToolRequest,
    all_dimension_names,
    generate_tool,
)
from pipeline.context import StageContext
from pipeline.runtime import map_items

DIM_UNITS = {"arm_spread": "deg", "tip_radius_ratio": "1", "tip_offset_ratio": "1"}


def run(ctx: StageContext) -> None:
    p = ctx.section
    order = [c for c in CATEGORIES for _ in range(p.per_category)]
    requests = [
        ToolRequest(
            category=c,
            ranges=getattr(p, c).model_dump(),
            density=getattr(p.density, c),
            grasp_fraction=p.grasp_fraction,
            n_points=p.points,
            n_dense=p.dense_samples,
            rng=ctx.rng(i),
        )
        for i, c in enumerate(order)
    ]
    tools = map_items(generate_tool, requests, label="tools")

    dim_names = all_dimension_names()
    w = ctx.writer("tools")
    w.write("points", np.stack([t.points for t in tools]))
    w.write("normals", np.stack([t.normals for t in tools]))
    w.write("part", np.stack([t.part for t in tools]))
    w.write("category", np.array([CATEGORIES.index(t.category) for t in tools]))
    w.write("dims", np.array([[t.dims.get(n, np.nan) for n in dim_names] for t in tools]))
    w.write("mass", np.array([t.mass for t in tools]))
    w.write("com", np.stack([t.com for t in tools]))
    w.write("inertia", np.stack([t.inertia for t in tools]))
    w.write("grasp_pose", np.stack([t.grasp_pose for t in tools]))
    w.write("grasp_half_gap", np.array([t.grasp_half_gap for t in tools]))
    w.write_ragged("vertex_offsets", {"vertices": [t.vertices for t in tools]})
    w.write_ragged("face_offsets", {"faces": [t.faces for t in tools]})
    w.write_ragged("hull_offsets", {"hull_part": [np.array([PART_NAMES.index(h.part) for h in t.hulls]) for t in tools]})
    w.write_ragged("hull_vertex_offsets", {"hull_vertices": [h.vertices for t in tools for h in t.hulls]})
    w.set_attrs(
        category_names=list(CATEGORIES),
        part_names=list(PART_NAMES),
        category_parts={c: list(v) for c, v in CATEGORY_PARTS.items()},
        dim_names=list(dim_names),
        dim_units={n: DIM_UNITS.get(n, "m") for n in dim_names},
    )
