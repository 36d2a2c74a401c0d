"""Two GelSight-Mini pads holding a tool: marker layout and the linear (stick) pad model.

One model gives both the in-hand compliance used by the dynamics (a 6x6 spring-damper between hand
and tool) and the per-marker loads read by the sensor, so the grasp wrench and the tactile field can
never disagree about the physics.

Conventions (all SI):
- Gripper frame G: origin midway between the pad centres; pads lie in G's x-z plane at y = +/-half_gap
  (pad 0 at +y, pad 1 at -y). The tool's grasp frame coincides with G at rest.
- Pad s has axes (e1, e2, n): e1, e2 span the pad plane (marker shear u_x, u_y), n is the pad's inward
  normal pointing from the pad into the tool. Both triads are right-handed.
- Markers: 7 rows (along e2) x 9 columns (along e1), 2 mm pitch, centred on the pad; index = row*9 + col.
- delta = (translation, rotation vector) of the tool relative to its rest pose in the hand, in G.
- pressure p (N per marker) and traction tau (N per marker, along e1/e2) are the loads the tool puts on the
  gel; marker field (u_x, u_y, e) = (tau / k_t, p / k_n): shear displacement and indentation depth.
- The grasp wrench is the wrench the tool exerts on the gripper, in G, about G's origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics.rotations import quat_to_matrix

ROWS = 7
COLS = 9
MARKERS = ROWS * COLS
PADS = 2
PITCH = 0.002  # m

# rows: e1, e2, n for each pad, in the gripper frame
PAD_AXES = np.array(
    [
        [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
        [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]],
    ]
)


def marker_grid() -> np.ndarray:
    """In-plane marker coordinates (63, 2) along (e1, e2), centred on the pad."""
    rows, cols = np.meshgrid(np.arange(ROWS), np.arange(COLS), indexing="ij")
    return np.stack([(cols - (COLS - 1) / 2) * PITCH, (rows - (ROWS - 1) / 2) * PITCH], axis=-1).reshape(MARKERS, 2)


def marker_row_col() -> tuple[np.ndarray, np.ndarray]:
    """Row and column index of each marker, (63,) each."""
    idx = np.arange(MARKERS)
    return idx // COLS, idx % COLS


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices [v]x for v of shape (..., 3)."""
    z = np.zeros_like(v[..., 0])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


@dataclass(frozen=True)
class PadModel:
    """Linear stick model of both pads.

    k_t, k_n: per-marker tangential and normal stiffness (N/m); damping: per-marker damping (N s/m),
    proportional to stiffness; preload: grip force per pad (N); half_gap: half the grasped thickness (m).
    """

    k_t: float
    k_n: float
    damping: float
    preload: float
    half_gap: float

    @classmethod
    def from_overall(
        cls, stiffness: float, damping: float, normal_ratio: float, preload: float, half_gap: float
    ) -> PadModel:
        """Split an overall tangential stiffness/damping (TacSL's convention) evenly over all markers."""
        n = PADS * MARKERS
        return cls(stiffness / n, normal_ratio * stiffness / n, damping / n, preload, half_gap)

    @classmethod
    def nominal(cls, k_t: float, k_n: float, half_gap: float) -> PadModel:
        """A rig's nominal linear model (no damping, no preload): what turns markers into a wrench."""
        return cls(k_t, k_n, 0.0, 0.0, half_gap)

    def marker_positions_world(self, hand_pose: np.ndarray) -> np.ndarray:
        """Marker positions (2, 63, 3) in the world for a gripper pose (7: xyz + quaternion xyzw)."""
        rot = quat_to_matrix(np.asarray(hand_pose[3:7], dtype=float))
        return self.marker_positions @ rot.T + np.asarray(hand_pose[:3], dtype=float)

    @property
    def marker_positions(self) -> np.ndarray:
        """Marker positions in the gripper frame, (2, 63, 3)."""
        grid = marker_grid()
        centres = np.array([[0.0, self.half_gap, 0.0], [0.0, -self.half_gap, 0.0]])
        return (
            centres[:, None, :]
            + grid[None, :, 0, None] * PAD_AXES[:, None, 0, :]
            + grid[None, :, 1, None] * PAD_AXES[:, None, 1, :]
        )

    def jacobians(self) -> np.ndarray:
        """d(marker-point displacement)/d(delta): (2, 63, 3, 6), d = t + w x r = [I, -[r]x] delta."""
        r = self.marker_positions
        eye = np.broadcast_to(np.eye(3), r.shape + (3,))
        return np.concatenate([eye, -skew(r)], axis=-1)

    def _marker_stiffness(self) -> np.ndarray:
        """Per-marker 3x3 stiffness in G, (2, 3, 3): k_t on the pad plane, k_n along the normal."""
        e1, e2, n = PAD_AXES[:, 0], PAD_AXES[:, 1], PAD_AXES[:, 2]
        outer = lambda a: a[:, :, None] * a[:, None, :]  # noqa: E731
        return self.k_t * (outer(e1) + outer(e2)) + self.k_n * outer(n)

    def stiffness(self) -> np.ndarray:
        """6x6 in-hand stiffness K: grasp wrench = K delta (the force on the tool is -K delta)."""
        j = self.jacobians()
        return np.einsum("smai,sab,smbj->ij", j, self._marker_stiffness(), j)

    def damping_matrix(self) -> np.ndarray:
        """6x6 damping, proportional to K with the per-marker damping/stiffness ratio."""
        return (self.damping / self.k_t) * self.stiffness()

    def _point_motion(self, delta: np.ndarray) -> np.ndarray:
        """Displacement of the tool material at each marker, in pad axes (..., 2, 63, 3)."""
        # the pad axes folded into the Jacobian once, then one BLAS matmul over all frames: the two einsums
        # over (frames, 2, 63, 3, 6) it replaced were 10 % of a simulated episode (bench/README.md)
        local = np.einsum("sba,smai->smbi", PAD_AXES, self.jacobians()).reshape(PADS * MARKERS * 3, 6)
        delta = np.asarray(delta, dtype=float)
        return (delta @ local.T).reshape(delta.shape[:-1] + (PADS, MARKERS, 3))

    def marker_loads(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pressure (..., 2, 63) and traction (..., 2, 63, 2) on the gel for in-hand displacement delta (..., 6)."""
        local = self._point_motion(np.asarray(delta, dtype=float))
        traction = self.k_t * local[..., :2]
        pressure = self.preload / MARKERS - self.k_n * local[..., 2]
        return pressure, traction

    def slip_velocity(self, delta_dot: np.ndarray) -> np.ndarray:
        """Relative tangential velocity of the tool over each marker (..., 2, 63, 2)."""
        return self._point_motion(np.asarray(delta_dot, dtype=float))[..., :2]

    def wrench_from_loads(self, pressure: np.ndarray, traction: np.ndarray) -> np.ndarray:
        """Grasp wrench (..., 6) in G from per-marker loads: what a tactile rig integrates over the pads."""
        e1, e2, n = PAD_AXES[:, 0], PAD_AXES[:, 1], PAD_AXES[:, 2]
        f = (
            traction[..., 0, None] * e1[:, None, :]
            + traction[..., 1, None] * e2[:, None, :]
            - pressure[..., None] * n[:, None, :]
        )
        force = f.sum(axis=(-3, -2))
        torque = np.cross(self.marker_positions, f).sum(axis=(-3, -2))
        return np.concatenate([force, torque], axis=-1)

    def markers_from_loads(self, pressure: np.ndarray, traction: np.ndarray) -> np.ndarray:
        """Base linear sensor response: (u_x, u_y, e) = (tau / k_t, p / k_n), shape (..., 2, 63, 3)."""
        return np.concatenate([traction / self.k_t, (pressure / self.k_n)[..., None]], axis=-1)

    def loads_from_markers(self, markers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse linear model: the loads a rig infers from a marker field (..., 2, 63, 3)."""
        return markers[..., 2] * self.k_n, markers[..., :2] * self.k_t
