"""Procedural tools: scrapers, crayons and peelers built from convex parts.

Each tool is a union of convex parts (pybullet collision hulls) and one watertight mesh (SDF and
sampling). Tool frame: z along the tool's long axis, the working end at z = 0 and the handle above it;
x across the blade; y the thin direction, along which the pads squeeze (see physics.pads).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

CATEGORIES: tuple[str, ...] = ("scraper", "crayon", "peeler")
PART_NAMES: tuple[str, ...] = ("handle", "blade", "edge", "body", "tip")
CATEGORY_PARTS: dict[str, tuple[str, ...]] = {
    "scraper": ("handle", "blade", "edge"),
    "crayon": ("body", "tip"),
    "peeler": ("handle", "blade"),
}
# dimension names per category; the generator draws each uniformly from its params range
DIMENSIONS: dict[str, tuple[str, ...]] = {
    "scraper": (
        "handle_length",
        "handle_width",
        "handle_thickness",
        "blade_width",
        "blade_height",
        "blade_thickness",
        "edge_height",
    ),
    "crayon": ("body_length", "radius", "tip_length", "tip_radius_ratio", "tip_offset_ratio"),
    "peeler": (
        "handle_length",
        "handle_radius",
        "arm_length",
        "arm_spread",
        "blade_height",
        "blade_thickness",
    ),
}
_OVERLAP = 0.0005  # parts overlap slightly so the boolean union never meets coplanar faces
_ARM = 0.004  # peeler arm cross-section (m)


@dataclass(frozen=True)
class ConvexPart:
    part: str
    vertices: np.ndarray  # (H, 3) in the tool frame; the part is their convex hull


@dataclass(frozen=True)
class ToolGeometry:
    """One procedural tool, everything in the tool frame and SI units."""

    category: str
    dims: dict[str, float]
    vertices: np.ndarray  # (V, 3) float64, watertight mesh
    faces: np.ndarray  # (F, 3) int64
    hulls: tuple[ConvexPart, ...]
    points: np.ndarray  # (P, 3) surface points, farthest-point sampled
    normals: np.ndarray  # (P, 3) outward unit normals
    part: np.ndarray  # (P,) index into PART_NAMES
    mass: float  # kg
    com: np.ndarray  # (3,)
    inertia: np.ndarray  # (3, 3) about the centre of mass, tool axes
    grasp_pose: np.ndarray  # (7,) gripper frame at rest in the tool frame: xyz + quaternion xyzw
    grasp_half_gap: float  # half the grasped thickness: where the pads touch


def draw_dims(category: str, ranges: Mapping[str, tuple[float, float]], rng: np.random.Generator) -> dict[str, float]:
    """Draw each dimension uniformly from its (lo, hi) range, in the fixed DIMENSIONS order."""
    return {name: float(rng.uniform(*ranges[name])) for name in DIMENSIONS[category]}


def _box(lo: np.ndarray | list[float], hi: np.ndarray | list[float]) -> np.ndarray:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    return lo + corners * (hi - lo)


def _circle(radius: float, z: float, centre_x: float = 0.0, sections: int = 32) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    return np.stack([centre_x + radius * np.cos(a), radius * np.sin(a), np.full_like(a, z)], -1)


# each builder returns (convex parts, (z_lo, z_hi) of the graspable handle, half the grasped thickness)
Built = tuple[list[ConvexPart], tuple[float, float], float]


def _scraper(d: Mapping[str, float]) -> Built:
    bw, bh, bt, eh = d["blade_width"], d["blade_height"], d["blade_thickness"], d["edge_height"]
    hw, ht, hl = d["handle_width"], d["handle_thickness"], d["handle_length"]
    # bevelled edge: a prism from the blade's full thickness down to a third of it at z = 0
    edge = np.concatenate(
        [_box([-bw / 2, -bt / 6, 0.0], [bw / 2, bt / 6, 0.0]), _box([-bw / 2, -bt / 2, eh], [bw / 2, bt / 2, eh])]
    )
    parts = [
        ConvexPart("edge", np.unique(edge, axis=0)),
        ConvexPart("blade", _box([-bw / 2, -bt / 2, eh - _OVERLAP], [bw / 2, bt / 2, bh])),
        ConvexPart("handle", _box([-hw / 2, -ht / 2, bh - 0.004], [hw / 2, ht / 2, bh + hl])),
    ]
    return parts, (bh, bh + hl), ht / 2


def _crayon(d: Mapping[str, float]) -> Built:
    r, tl, bl = d["radius"], d["tip_length"], d["body_length"]
    # oblique frustum: the worn tip sits off the axis, which makes the crayon asymmetric
    tip = np.concatenate([_circle(r, tl), _circle(d["tip_radius_ratio"] * r, 0.0, d["tip_offset_ratio"] * r)])
    parts = [
        ConvexPart("tip", tip),
        ConvexPart("body", np.concatenate([_circle(r, tl - _OVERLAP), _circle(r, tl + bl)])),
    ]
    return parts, (tl, tl + bl), r


def _peeler(d: Mapping[str, float]) -> Built:
    """Y-peeler: a round handle, two arms spreading from its end, the blade spanning the arms."""
    hr, hl, al = d["handle_radius"], d["handle_length"], d["arm_length"]
    a, bh, bt = np.deg2rad(d["arm_spread"]), d["blade_height"], d["blade_thickness"]
    z_end = bh / 2  # arm ends at the blade's mid-height, blade bottom at z = 0
    z_root = z_end + al * np.cos(a)
    half_span = al * np.sin(a)
    parts: list[ConvexPart] = []
    for side in (-1.0, 1.0):
        root = np.array([0.0, 0.0, z_root + _ARM])
        tip = np.array([side * half_span, 0.0, z_end])
        # arms as thick as the blade, so their ends do not poke out of its faces as sharp wedges
        cross = np.array([[dx, dy, 0.0] for dx in (-_ARM / 2, _ARM / 2) for dy in (-bt / 2, bt / 2)])
        parts.append(ConvexPart("handle", np.concatenate([root + cross, tip + cross])))
    parts.append(ConvexPart("blade", _box([-half_span - _ARM, -bt / 2, 0.0], [half_span + _ARM, bt / 2, bh])))
    parts.append(ConvexPart("handle", np.concatenate([_circle(hr, z_root - 0.002), _circle(hr, z_root + hl)])))
    return parts, (z_root, z_root + hl), hr


_BUILDERS = {"scraper": _scraper, "crayon": _crayon, "peeler": _peeler}


def _hull_mesh(vertices: np.ndarray) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(vertices)


def _hull_signed_distance(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Max over the hull's face planes: 0 on the hull's surface, > 0 outside (a lower bound on distance)."""
    eq = ConvexHull(vertices).equations  # n . x + d <= 0 inside, n outward unit
    return (points @ eq[:, :3].T + eq[:, 3]).max(axis=1)


def part_of_points(points: np.ndarray, hulls: tuple[ConvexPart, ...] | list[ConvexPart]) -> np.ndarray:
    """(P,) int64 part index of surface points: the part whose hull surface each lies on (signed distance ~ 0)."""
    dist = np.stack([_hull_signed_distance(points, h.vertices) for h in hulls], axis=1)
    return np.array([PART_NAMES.index(h.part) for h in hulls])[np.argmin(np.abs(dist), axis=1)]


def farthest_point_sampling(points: np.ndarray, count: int) -> np.ndarray:
    """Indices of `count` farthest-point samples, starting from index 0 (deterministic)."""
    if not 0 < count <= len(points):
        raise ValueError(f"farthest point sampling: expected 0 < count <= {len(points)} points, found count {count}")
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = 0
    dist = np.sum((points - points[0]) ** 2, axis=1)
    for k in range(1, count):  # inherent sequential dependency; each step is vectorized over points
        chosen[k] = int(np.argmax(dist))
        dist = np.minimum(dist, np.sum((points - points[chosen[k]]) ** 2, axis=1))
    return chosen


def build_tool(
    category: str,
    dims: Mapping[str, float],
    *,
    density: float,
    grasp_fraction: float,
    n_points: int,
    n_dense: int,
    rng: np.random.Generator,
) -> ToolGeometry:
    """Build one tool from drawn dimensions: hulls, union mesh, sampled points, mass properties, grasp."""
    if category not in _BUILDERS:
        raise ValueError(f"unknown tool category {category!r}; expected one of {CATEGORIES}")
    hulls, (handle_lo, handle_hi), half_gap = _BUILDERS[category](dims)
    mesh = trimesh.boolean.union([_hull_mesh(h.vertices) for h in hulls], engine="manifold")
    if not mesh.is_watertight or mesh.volume <= 0:
        raise RuntimeError(f"{category} mesh is not a closed solid for dims {dict(dims)}")
    mesh.density = density

    dense, face_idx = trimesh.sample.sample_surface(mesh, n_dense, seed=rng)
    pick = farthest_point_sampling(np.asarray(dense), n_points)
    points = np.asarray(dense)[pick]
    normals = np.asarray(mesh.face_normals)[face_idx[pick]]
    part = part_of_points(points, hulls)

    grasp_z = handle_lo + grasp_fraction * (handle_hi - handle_lo)
    grasp_pose = np.array([0.0, 0.0, grasp_z, 0.0, 0.0, 0.0, 1.0])
    return ToolGeometry(
        category=category,
        dims=dict(dims),
        vertices=np.asarray(mesh.vertices, dtype=np.float64),
        faces=np.asarray(mesh.faces, dtype=np.int64),
        hulls=tuple(hulls),
        points=points,
        normals=normals,
        part=part.astype(np.int64),
        mass=float(mesh.mass),
        com=np.asarray(mesh.center_mass, dtype=np.float64),
        inertia=np.asarray(mesh.moment_inertia, dtype=np.float64),
        grasp_pose=grasp_pose,
        grasp_half_gap=float(half_gap),
    )


@dataclass(frozen=True)
class ToolRequest:
    """Everything needed to generate one tool: picklable, so generation can run on any dask worker."""

    category: str
    ranges: dict[str, tuple[float, float]]
    density: float
    grasp_fraction: float
    n_points: int
    n_dense: int
    rng: np.random.Generator


def generate_tool(req: ToolRequest) -> ToolGeometry:
    dims = draw_dims(req.category, req.ranges, req.rng)
    return build_tool(
        req.category,
        dims,
        density=req.density,
        grasp_fraction=req.grasp_fraction,
        n_points=req.n_points,
        n_dense=req.n_dense,
        rng=req.rng,
    )


def all_dimension_names() -> tuple[str, ...]:
    """Union of every category's dimension names, in first-seen order (columns of the `dims` array)."""
    return tuple(dict.fromkeys(n for c in CATEGORIES for n in DIMENSIONS[c]))
