"""Rig errors of a synthetic world that no library effect models: how a real rig sees its tool and its gel.

Three groups (worlds/*.yaml `rig`, schemas.world.RigModel), each off by default:
- the tool's recorded pose: a rigid per-episode error (hand-eye and grasp estimation) and a slow in-hand
  slip the recorded poses do not show, both about the grasp centre in the gripper frame;
- the tool's scan: one camera's view (the points whose normals face it) with the fingers occluding the
  grasped part, resampled to the model's point count;
- the sensor beyond the library: a gain per pad, an illumination-like gain that varies over the pad, a
  depth baseline (the gel's reference frame taken at another preload) and tracking outliers.
The world's truth (oracle) is always computed from the true poses and the scanned points' true positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from physics.pads import PADS, marker_grid
from physics.rotations import matrix_to_quat, quat_to_matrix, rotvec_to_matrix
from physics.tools import ToolGeometry, farthest_point_sampling, part_of_points
from schemas.base import any_positive


# ------------------------------------------------------------------------------------------- pose
@dataclass(frozen=True)
class PoseError:
    """Std per axis of the per-episode offset (m, rad) and of the slip rate (m/s, rad/s), gripper frame."""

    translation: float = 0.0
    rotation: float = 0.0
    slip_translation: float = 0.0
    slip_rotation: float = 0.0

    @property
    def active(self) -> bool:
        return any_positive(self)


def _pose_matrix(pose: np.ndarray) -> np.ndarray:
    """(..., 7) xyz + quaternion xyzw -> (..., 4, 4)."""
    m = np.zeros(pose.shape[:-1] + (4, 4))
    m[..., :3, :3] = quat_to_matrix(pose[..., 3:])
    m[..., :3, 3] = pose[..., :3]
    m[..., 3, 3] = 1.0
    return m


def _matrix_pose(m: np.ndarray) -> np.ndarray:
    return np.concatenate([m[..., :3, 3], matrix_to_quat(m[..., :3, :3])], axis=-1)


def recorded_tool_pose(
    t: np.ndarray, hand_pose: np.ndarray, tool_pose: np.ndarray, err: PoseError, rng: np.random.Generator
) -> np.ndarray:
    """(T, 7) the tool pose a rig records for one episode: the true in-hand pose composed with an error
    dT(t) = (offset + rate * (t - t_0)) applied in the gripper frame, so it turns about the grasp centre."""
    if not err.active:
        return tool_pose.copy()
    scales = np.array([err.translation, err.rotation, err.slip_translation, err.slip_rotation])
    offset_t, offset_r, rate_t, rate_r = rng.normal(0.0, 1.0, size=(4, 3)) * scales[:, None]
    dt = (np.asarray(t, dtype=np.float64) - t[0])[:, None]
    delta = np.zeros((len(t), 4, 4))
    delta[:, :3, :3] = rotvec_to_matrix(offset_r + rate_r * dt)
    delta[:, :3, 3] = offset_t + rate_t * dt
    delta[:, 3, 3] = 1.0
    hand = _pose_matrix(hand_pose)
    in_hand = np.linalg.solve(hand, _pose_matrix(tool_pose))
    return _matrix_pose(hand @ delta @ in_hand)


# ------------------------------------------------------------------------------------------- scan
@dataclass(frozen=True)
class ScanModel:
    """One-sided view: a camera direction drawn per tool, `elevation` (rad) above the plane normal to the
    tool axis; `finger_radius` (m): points this close to the grasp axis's pads are occluded; `dense`: surface
    samples the view is cut from before farthest-point resampling."""

    one_sided: bool = False
    elevation: float = 0.5
    finger_radius: float = 0.0
    dense: int = 20000

    @property
    def active(self) -> bool:
        return self.one_sided or self.finger_radius > 0


@dataclass(frozen=True)
class Scan:
    points: np.ndarray  # (P, 3) true positions, tool frame
    normals: np.ndarray  # (P, 3)
    part: np.ndarray  # (P,) index into PART_NAMES
    view: np.ndarray | None = None  # (3,) the camera direction (tool frame) of a one-sided scan


def scan_tool(tool: ToolGeometry, scan: ScanModel, rng: np.random.Generator) -> Scan:
    """The tool as one scan sees it: dense surface samples cut to the visible, unoccluded ones, then
    farthest-point resampled to the generator's point count (the model's input size)."""
    if not scan.active:
        return Scan(tool.points, tool.normals, tool.part)
    mesh = trimesh.Trimesh(tool.vertices, tool.faces, process=False)
    dense, face = trimesh.sample.sample_surface(mesh, scan.dense, seed=rng)
    dense, normals = np.asarray(dense), np.asarray(mesh.face_normals)[face]
    keep, view = np.ones(len(dense), dtype=bool), None
    if scan.one_sided:
        a = rng.uniform(0.0, 2 * np.pi)
        view = np.array(
            [np.cos(a) * np.cos(scan.elevation), np.sin(a) * np.cos(scan.elevation), np.sin(scan.elevation)]
        )
        keep &= normals @ view > 0.0
    if scan.finger_radius > 0:
        # the pads press on the tool's faces normal to the gripper's y axis, around the grasp centre
        rel = dense - tool.grasp_pose[:3]
        keep &= np.hypot(rel[:, 0], rel[:, 2]) > scan.finger_radius
    n = len(tool.points)
    if keep.sum() < n:
        raise ValueError(
            f"scan of a {tool.category}: {int(keep.sum())} visible samples, fewer than the {n} points "
            "the model takes (raise world.rig.scan.dense)"
        )
    pts, nrm = dense[keep], normals[keep]
    pick = farthest_point_sampling(pts, n)
    return Scan(pts[pick], nrm[pick], part_of_points(pts[pick], tool.hulls), view)


# ------------------------------------------------------------------------------------------- sensor
@dataclass(frozen=True)
class RigSensor:
    """pad_gain: gain of each pad's camera; shading: relative gain loss at the pad's corners (vignetting,
    g = 1 - shading * (r / r_corner)^2); depth_offset: added to every marker's depth channel (m);
    outlier_rate: probability a marker of a frame is mistracked, by a jump of std outlier_size (m)."""

    pad_gain: tuple[float, float] = (1.0, 1.0)
    shading: float = 0.0
    depth_offset: float = 0.0
    outlier_rate: float = 0.0
    outlier_size: float = 0.0

    @property
    def active(self) -> bool:
        return self.pad_gain != (1.0, 1.0) or self.shading > 0 or self.depth_offset != 0 or self.outlier_rate > 0


def _shading() -> np.ndarray:
    r2 = np.sum(marker_grid() ** 2, axis=1)
    return r2 / r2.max()


def apply_rig_sensor(markers: np.ndarray, sensor: RigSensor, rng: np.random.Generator) -> np.ndarray:
    """markers (T, 2, 63, 3) -> what this rig's cameras and tracker report (gain, shading, baseline, outliers)."""
    if not sensor.active:
        return markers
    gain = np.asarray(sensor.pad_gain, dtype=np.float64).reshape(PADS, 1) * (1.0 - sensor.shading * _shading())
    out = markers * gain[None, :, :, None]
    out[..., 2] += sensor.depth_offset
    if sensor.outlier_rate > 0:
        hit = rng.random(out.shape[:-1]) < sensor.outlier_rate
        out = out + hit[..., None] * rng.normal(0.0, sensor.outlier_size, size=out.shape)
    return out
