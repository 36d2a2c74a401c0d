"""Schema of artifacts/tools.zarr: the procedural tool set."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec, RaggedSpec, offsets_dim

TOOLS = ArtifactSpec(
    name="tools",
    version=1,
    description="Procedural tools in their own frames: surface points, parts, mass properties, meshes, hulls",
    sizes={"xyz": 3, "pose": 7, "i": 3, "j": 3, "corner": 3},
    arrays={
        "points": ArraySpec(
            dims=("tool", "point", "xyz"),
            dtype="float32",
            units="m",
            description="farthest-point samples of the surface, tool frame",
        ),
        "normals": ArraySpec(
            dims=("tool", "point", "xyz"),
            dtype="float32",
            units="1",
            bounds=(-1.0, 1.0),
            description="outward unit normals at the points",
        ),
        "part": ArraySpec(
            dims=("tool", "point"),
            dtype="int8",
            units="index",
            description="part of each point, index into attrs part_names",
        ),
        "category": ArraySpec(
            dims=("tool",), dtype="int8", units="index", description="index into attrs category_names"
        ),
        "dims": ArraySpec(
            dims=("tool", "dim"),
            dtype="float64",
            units="see attrs dim_units",
            description="drawn dimensions, attrs dim_names; NaN where not of the category",
        ),
        "mass": ArraySpec(dims=("tool",), dtype="float64", units="kg", bounds=(0.0, 10.0)),
        "com": ArraySpec(dims=("tool", "xyz"), dtype="float64", units="m", description="centre of mass"),
        "inertia": ArraySpec(
            dims=("tool", "i", "j"),
            dtype="float64",
            units="kg m^2",
            description="inertia tensor about the centre of mass, tool axes",
        ),
        "grasp_pose": ArraySpec(
            dims=("tool", "pose"),
            dtype="float64",
            units="m | quaternion xyzw",
            description="gripper frame at rest in the tool frame",
        ),
        "grasp_half_gap": ArraySpec(dims=("tool",), dtype="float64", units="m", bounds=(0.0, 0.05)),
        "vertices": ArraySpec(dims=("vertex", "xyz"), dtype="float64", units="m"),
        "vertex_offsets": ArraySpec(dims=(offsets_dim("tool"),), dtype="int64", units="index"),
        "faces": ArraySpec(
            dims=("face", "corner"),
            dtype="int32",
            units="index",
            description="vertex indices local to the tool's own vertex block",
        ),
        "face_offsets": ArraySpec(dims=(offsets_dim("tool"),), dtype="int64", units="index"),
        "hull_part": ArraySpec(
            dims=("hull",),
            dtype="int8",
            units="index",
            description="part of each convex hull, index into attrs part_names",
        ),
        "hull_offsets": ArraySpec(dims=(offsets_dim("tool"),), dtype="int64", units="index"),
        "hull_vertices": ArraySpec(dims=("hull_vertex", "xyz"), dtype="float64", units="m"),
        "hull_vertex_offsets": ArraySpec(dims=(offsets_dim("hull"),), dtype="int64", units="index"),
    },
    ragged=(
        RaggedSpec(offsets="vertex_offsets", over="tool", data=("vertices",)),
        RaggedSpec(offsets="face_offsets", over="tool", data=("faces",)),
        RaggedSpec(offsets="hull_offsets", over="tool", data=("hull_part",)),
        RaggedSpec(offsets="hull_vertex_offsets", over="hull", data=("hull_vertices",)),
    ),
    attrs=("category_names", "part_names", "category_parts", "dim_names", "dim_units"),
)
