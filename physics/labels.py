"""Dense per-point labels on the tool surface: soft contact probability (here) and extrapolated forces
(physics.force_labels), and the placing of tool points at recorded poses both use.

docs/design.md 5.4 and the paper's appendix ("Soft Contact Probability Labeling"). Pure numerics: no I/O; stages
feed arrays in and store arrays out.

Sign convention (paper erratum, docs/paper-errata.md): s is Open3D's signed distance to the
environment (s < 0 inside it); the paper's d is the penetration depth d = -s (d > 0 penetrating).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import trimesh

from physics.environment import Environment
from physics.rotations import quat_to_matrix
from schemas.params.labels import LabelForceParams, LabelProbParams

if TYPE_CHECKING:  # imported where an SDF is built: train and evaluate read labels, they build none (0.5 s)
    import open3d as o3d

#: the labels' defaults are the params section's (schemas/params/labels.py), stated once there
_PROB, _FORCE = LabelProbParams(), LabelForceParams()


# ---------------------------------------------------------------------------------------------
# Soft contact probability (docs/design.md 5.4)
# ---------------------------------------------------------------------------------------------


def prob_length_scale(half_gap: float = _PROB.half_gap, k: float = _PROB.k) -> float:
    """λ such that exp(-(half_gap/λ)^k) = 0.5, i.e. λ = half_gap / (ln 2)^(1/k)."""
    return float(half_gap / np.log(2.0) ** (1.0 / k))


def contact_probability(sdf: np.ndarray, k: float = _PROB.k, half_gap: float = _PROB.half_gap) -> np.ndarray:
    """c = exp(-(max(s, 0)/λ)^k): 1 when penetrating (s <= 0), 0.5 at a `half_gap` gap (the label's half
    point, not the pads' half grasp thickness of physics.pads).

    Uses max(s, 0) = max(-d, 0) with d = -s; the paper's literal "d < 0 is penetration" would give
    c = 1 to every far point (see docs/paper-errata.md).
    """
    lam = prob_length_scale(half_gap, k)
    gap = np.maximum(np.asarray(sdf, dtype=np.float64), 0.0)
    return np.exp(-((gap / lam) ** k))


def depth_modulation(sdf: np.ndarray, d_thresh: float = _FORCE.d_thresh) -> np.ndarray:
    """S(d) = sqrt(ReLU(1 - d/d_thresh)) with d = -s: 1 at the surface, 0 at a |d_thresh| gap.

    Grows as sqrt(1 + depth/|d_thresh|) with penetration (sqrt(2) at 5 mm), so deeper points carry
    more of the interpolated force; points beyond the gap threshold carry none.
    """
    if d_thresh >= 0.0:
        raise ValueError(f"d_thresh must be negative (a gap), got {d_thresh}")
    d = -np.asarray(sdf, dtype=np.float64)
    return np.sqrt(np.maximum(1.0 - d / d_thresh, 0.0))


class EnvironmentSDF:
    """Signed distance to a closed environment mesh via Open3D's RaycastingScene (s < 0 inside).

    Open3D decides inside/outside by counting ray crossings, so every mesh must be watertight and
    the meshes must not intersect each other; pass a single union (Environment.mesh()) when parts
    touch. Picklable (rebuilds the scene from the stored triangles) so it can ship to dask workers.
    """

    __slots__ = ("_vertices", "_triangles", "_scene", "nsamples", "nthreads")

    def __init__(
        self,
        meshes: trimesh.Trimesh | Sequence[trimesh.Trimesh],
        nsamples: int = 1,
        nthreads: int = 0,
    ) -> None:
        mesh_list = [meshes] if isinstance(meshes, trimesh.Trimesh) else list(meshes)
        if not mesh_list:
            raise ValueError("EnvironmentSDF needs at least one mesh")
        for m in mesh_list:
            if not m.is_watertight:
                raise ValueError("compute_signed_distance needs watertight meshes (sign by ray parity)")
        # nsamples: odd number of rays voting on inside/outside (Open3D 0.20 signature).
        if nsamples < 1 or nsamples % 2 == 0:
            raise ValueError(f"nsamples must be a positive odd number, got {nsamples}")
        self.nsamples = int(nsamples)
        self.nthreads = int(nthreads)
        self._vertices = [np.ascontiguousarray(m.vertices, dtype=np.float32) for m in mesh_list]
        self._triangles = [np.ascontiguousarray(m.faces, dtype=np.uint32) for m in mesh_list]
        self._scene = self._build()

    def _build(self) -> o3d.t.geometry.RaycastingScene:
        import open3d as o3d

        scene = o3d.t.geometry.RaycastingScene()
        for v, f in zip(self._vertices, self._triangles, strict=True):
            scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
        return scene

    @classmethod
    def from_environment(cls, env: Environment, nsamples: int = 1, nthreads: int = 0) -> EnvironmentSDF:
        # The union, not env.meshes(): the cylinder touches the table top, and touching separate
        # meshes break the ray-parity sign test along the contact line.
        return cls(env.mesh(), nsamples=nsamples, nthreads=nthreads)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) points → (...) float64 signed distance; one Open3D call for the whole batch."""
        pts = np.asarray(points)
        if pts.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., 3), got {pts.shape}")
        lead = pts.shape[:-1]
        if pts.size == 0:
            return np.zeros(lead, dtype=np.float64)
        import open3d as o3d

        # Open3D wants a float32 tensor with >= 2 dims; flatten so a single point also works.
        q = o3d.core.Tensor(np.ascontiguousarray(pts.reshape(-1, 3), dtype=np.float32))
        s = self._scene.compute_signed_distance(q, nthreads=self.nthreads, nsamples=self.nsamples)
        return s.numpy().astype(np.float64).reshape(lead)

    def __getstate__(self) -> dict[str, Any]:
        return {
            "vertices": self._vertices,
            "triangles": self._triangles,
            "nsamples": self.nsamples,
            "nthreads": self.nthreads,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._vertices = state["vertices"]
        self._triangles = state["triangles"]
        self.nsamples = state["nsamples"]
        self.nthreads = state["nthreads"]
        self._scene = self._build()


# ---------------------------------------------------------------------------------------------
# Placing tool points at recorded poses
# ---------------------------------------------------------------------------------------------


def place_points(points_tool: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Tool-frame points (P, 3) at poses (F, 7) = xyz + quaternion xyzw → world points (F, P, 3)."""
    pts = np.asarray(points_tool, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    rot = quat_to_matrix(poses[:, 3:7])
    return np.matmul(pts, rot.transpose(0, 2, 1)) + poses[:, None, :3]  # matmul uses BLAS; einsum here did not


def place_points_per_frame(points_tool: np.ndarray, tool: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Each frame's own tool's points, (T, P, 3): points_tool (tools, P, 3) indexed by tool (T,), poses (T, 7)."""
    rot = quat_to_matrix(poses[:, 3:])
    return np.matmul(points_tool[tool], rot.transpose(0, 2, 1)) + poses[:, None, :3]


# ---------------------------------------------------------------------------------------- per episode
@dataclass(frozen=True)
class EpisodeGeometry:
    """What the labelers need of one episode: tool points (tool frame), tool poses, the environment."""

    points_tool: np.ndarray  # (P, 3)
    poses: np.ndarray  # (F, 7) xyz + quaternion xyzw
    environment: np.ndarray  # Environment.to_vector()


def episode_sdf(geo: EpisodeGeometry, frames_per_call: int = _PROB.frames_per_call) -> np.ndarray:
    """Signed distance (F, P) of the episode's tool points to its environment, batched over frames."""
    sdf_fn = EnvironmentSDF.from_environment(Environment.from_vector(geo.environment))
    sdf = np.zeros((len(geo.poses), len(geo.points_tool)))
    for i in range(0, len(geo.poses), frames_per_call):
        sdf[i : i + frames_per_call] = sdf_fn.signed_distance(
            place_points(geo.points_tool, geo.poses[i : i + frames_per_call])
        )
    return sdf


def episode_probabilities(
    geo: EpisodeGeometry,
    k: float = _PROB.k,
    half_gap: float = _PROB.half_gap,
    frames_per_call: int = _PROB.frames_per_call,
) -> tuple[np.ndarray, np.ndarray]:
    """(prob (F, P), sdf (F, P)) of one episode."""
    sdf = episode_sdf(geo, frames_per_call)
    return contact_probability(sdf, k=k, half_gap=half_gap), sdf
