"""Stage `tools`: procedural tool instances → artifacts/tools.zarr."""

from __future__ import annotations

from physics.tools import CATEGORIES, ToolRequest, generate_tool
from pipeline.context import StageContext
from pipeline.runtime import map_items
from schemas.params import ToolsParams
from stages.tools_codec import write_tools


def run(ctx: StageContext) -> None:
    p = ctx.section_as(ToolsParams)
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
    write_tools(ctx.writer("tools"), tools)
