"""The codec of artifacts/tools.zarr (schemas/tools.py): `write_tools` lays out the procedural tools, field by
field, and `tool_geometry` rebuilds one as the domain object the simulator takes; the two are inverse (tested)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from physics.tools import CATEGORIES, CATEGORY_PARTS, PART_NAMES, ConvexPart, ToolGeometry, all_dimension_names
from pipeline.store import Artifact, ArtifactWriter

DIM_UNITS = {"arm_spread": "deg", "tip_radius_ratio": "1", "tip_offset_ratio": "1"}


def write_tools(w: ArtifactWriter, tools: Sequence[ToolGeometry]) -> None:
    """Every tool's arrays and the group's attrs (names of categories, parts and dims, the dims' units)."""
    dim_names = all_dimension_names()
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
    w.write_ragged(
        "hull_offsets", {"hull_part": [np.array([PART_NAMES.index(h.part) for h in t.hulls]) for t in tools]}
    )
    w.write_ragged("hull_vertex_offsets", {"hull_vertices": [h.vertices for t in tools for h in t.hulls]})
    w.set_attrs(
        category_names=list(CATEGORIES),
        part_names=list(PART_NAMES),
        category_parts={c: list(v) for c, v in CATEGORY_PARTS.items()},
        dim_names=list(dim_names),
        dim_units={n: DIM_UNITS.get(n, "m") for n in dim_names},
    )


def tool_geometry(tools: Artifact, i: int) -> ToolGeometry:
    """Rebuild tool `i` of tools.zarr as the domain object the simulator takes."""
    names = tools.attrs["part_names"]
    cats = tools.attrs["category_names"]
    dims = {
        n: float(v) for n, v in zip(tools.attrs["dim_names"], tools.numpy("dims")[i], strict=True) if np.isfinite(v)
    }
    hull_lo, hull_hi = tools.numpy("hull_offsets")[i : i + 2]
    hv_off = tools.numpy("hull_vertex_offsets")
    hulls = tuple(
        ConvexPart(names[int(tools.numpy("hull_part")[h])], tools.numpy("hull_vertices")[hv_off[h] : hv_off[h + 1]])
        for h in range(int(hull_lo), int(hull_hi))
    )
    return ToolGeometry(
        category=cats[int(tools.numpy("category")[i])],
        dims=dims,
        vertices=tools.ragged("vertex_offsets", "vertices", i),
        faces=tools.ragged("face_offsets", "faces", i).astype(np.int64),
        hulls=hulls,
        points=tools.numpy("points")[i].astype(np.float64),
        normals=tools.numpy("normals")[i].astype(np.float64),
        part=tools.numpy("part")[i].astype(np.int64),
        mass=float(tools.numpy("mass")[i]),
        com=tools.numpy("com")[i],
        inertia=tools.numpy("inertia")[i],
        grasp_pose=tools.numpy("grasp_pose")[i],
        grasp_half_gap=float(tools.numpy("grasp_half_gap")[i]),
    )
