"""The static environment of an episode: a table box and, for peelers, a carrot-like cylinder on it.

One description feeds both pybullet (primitive collision shapes) and the SDF labelers (a watertight
mesh), so the labels are computed against exactly the geometry the dynamics collided with.
World frame: z up, table top at z = table_z, table centred on the world origin in x-y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

VECTOR_FIELDS = (
    "table_z",
    "table_half_x",
    "table_half_y",
    "table_half_z",
    "cylinder_radius",
    "cylinder_half_length",
    "cylinder_x",
    "cylinder_y",
)


@dataclass(frozen=True)
class Environment:
    """table_*: top height and half extents (m); cylinder_radius 0 means no cylinder.

    The cylinder lies on the table top with its axis along world x, centred at (cylinder_x, cylinder_y).
    """

    table_z: float
    table_half_x: float = 0.4
    table_half_y: float = 0.4
    table_half_z: float = 0.05
    cylinder_radius: float = 0.0
    cylinder_half_length: float = 0.0
    cylinder_x: float = 0.0
    cylinder_y: float = 0.0

    @property
    def has_cylinder(self) -> bool:
        return self.cylinder_radius > 0.0

    @property
    def table_center(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.table_z - self.table_half_z])

    @property
    def cylinder_center(self) -> np.ndarray:
        return np.array([self.cylinder_x, self.cylinder_y, self.table_z + self.cylinder_radius])

    def to_vector(self) -> np.ndarray:
        """Fixed-length float64 vector (order VECTOR_FIELDS) for per-episode storage."""
        return np.array([getattr(self, f) for f in VECTOR_FIELDS], dtype=np.float64)

    @classmethod
    def from_vector(cls, v: np.ndarray) -> Environment:
        return cls(**{f: float(x) for f, x in zip(VECTOR_FIELDS, v, strict=True)})

    def meshes(self) -> list[trimesh.Trimesh]:
        """The environment's closed primitive meshes in the world frame (table first)."""
        table = trimesh.creation.box(
            extents=2 * np.array([self.table_half_x, self.table_half_y, self.table_half_z]),
            transform=trimesh.transformations.translation_matrix(self.table_center),
        )
        out = [table]
        if self.has_cylinder:
            # trimesh cylinders run along z; rotate onto world x
            rot = trimesh.transformations.rotation_matrix(np.pi / 2, [0.0, 1.0, 0.0])
            rot[:3, 3] = self.cylinder_center
            out.append(
                trimesh.creation.cylinder(
                    radius=self.cylinder_radius, height=2 * self.cylinder_half_length, sections=64, transform=rot
                )
            )
        return out

    def mesh(self) -> trimesh.Trimesh:
        """One watertight mesh of the whole environment (union of the primitives)."""
        parts = self.meshes()
        if len(parts) == 1:
            return parts[0]
        return trimesh.boolean.union(parts, engine="manifold")


def draw_environment(
    category: str,
    table_heights: tuple[float, ...],
    rng: np.random.Generator,
    carrot_radius: tuple[float, float] = (0.012, 0.02),
    carrot_half_length: tuple[float, float] = (0.06, 0.1),
) -> Environment:
    """An episode's environment: a table at one of the given heights; for peelers a carrot on it."""
    table_z = float(table_heights[int(rng.integers(len(table_heights)))])
    if category != "peeler":
        return Environment(table_z=table_z)
    return Environment(
        table_z=table_z,
        cylinder_radius=float(rng.uniform(*carrot_radius)),
        cylinder_half_length=float(rng.uniform(*carrot_half_length)),
    )
