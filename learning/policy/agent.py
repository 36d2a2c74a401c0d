"""The policy in closed loop, and the observations it is trained on: a control step's rig view turned into the
variant's cloud (the contact-field model run on the step's marker stream: the SCField at every step), the last
T_obs of them stacked, a chunk of T actions sampled and the first T_action executed before replanning
(diffusion_policy's receding horizon).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from learning.policy.diffusion import DiffusionPolicy, PolicyData
from learning.policy.features import PolicyVariant, StepView, cloud, low_dim
from learning.predict import Model, predict
from learning.samples import frame_inputs
from physics.environment import Environment
from physics.rotations import quat_to_matrix

#: (tool points W (P, 3), calibrated marker stream (F, 2, 63, 3), newest frame, hand pose (7,), table z, half gap,
#: the carrot's scan W (C, 3) on peeling else None) -> (prob (P,), force (P, 3)): one contact field per control step
ContactField = Callable[
    [np.ndarray, np.ndarray, int, np.ndarray, float, float, np.ndarray | None], tuple[np.ndarray, np.ndarray]
]


class ModelField:
    """A trained contact-field model (learning.predict) as a ContactField on the environment the rig measured:
    the table at its measured height, and on peeling the carrot fitted to the rig's scan of it."""

    def __init__(self, model: Model, rng: np.random.Generator, env_points: int, env_radius: float) -> None:
        self.model, self.rng, self.env_points, self.env_radius = model, rng, env_points, env_radius
        self._meshes: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._carrot: tuple[bytes, tuple[np.ndarray, np.ndarray]] | None = None  # the latest scan's mesh

    def mesh(self, table_z: float, carrot: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(vertices, faces) of the measured environment; a trial's or a demo's steps share one carrot scan, so
        the latest one's mesh is kept."""
        if carrot is not None:
            from physics.policy_env.peel import scanned_mesh

            key = np.float64(table_z).tobytes() + np.ascontiguousarray(carrot, dtype=np.float64).tobytes()
            if self._carrot is None or self._carrot[0] != key:
                self._carrot = (key, scanned_mesh(carrot, table_z))
            return self._carrot[1]
        if table_z not in self._meshes:
            m = Environment(table_z=table_z).mesh()
            self._meshes[table_z] = (np.asarray(m.vertices), np.asarray(m.faces))
        return self._meshes[table_z]

    def __call__(
        self,
        points: np.ndarray,
        markers: np.ndarray,
        frame: int,
        hand_pose: np.ndarray,
        table_z: float,
        half_gap: float,
        carrot: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        f = frame_inputs(points, self.mesh(table_z, carrot), half_gap, hand_pose, markers[: frame + 1], frame)
        out = predict(self.model, [f], self.rng, env_points=self.env_points, env_radius=self.env_radius, batch=1)
        return out.prob[0], out.force[0]


def place(points_tool: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Tool-frame points (P, 3) at a pose (7,)."""
    return points_tool @ quat_to_matrix(pose[3:]).T + pose[:3]


@dataclass(frozen=True)
class StepInputs:
    """One control step as the rig reported it (a demo's row or a live observation)."""

    scan_points: np.ndarray  # (P, 3) tool frame
    parts: np.ndarray  # (P, 3)
    tool_pose: np.ndarray  # (7,) recorded
    hand_pose: np.ndarray
    command_pose: np.ndarray
    markers: np.ndarray  # (F, 2, 63, 3) calibrated, the stream so far
    frame: int  # the newest frame of the stream
    table_z: float  # measured
    half_gap: float
    truth: tuple[np.ndarray, np.ndarray] | None = None  # (prob, force): the world's, for oracle-cf only
    carrot_points: np.ndarray | None = None  # (C, 3) W: the rig's scan of the carrot, on peeling only


def step_view(variant: PolicyVariant, s: StepInputs, field: ContactField | None) -> StepView:
    points = place(s.scan_points, s.tool_pose)
    prob = force = None
    if variant.field == "oracle":
        if s.truth is None:
            raise ValueError("oracle-cf needs the world's contact truth of the step")
        prob, force = s.truth
    elif variant.field is not None:
        if field is None:
            raise ValueError(f"variant {variant.name} needs the contact-field model {variant.field}")
        prob, force = field(points, s.markers, s.frame, s.hand_pose, s.table_z, s.half_gap, s.carrot_points)
    return StepView(
        points,
        s.parts,
        s.table_z,
        s.hand_pose,
        s.command_pose,
        s.markers[s.frame],
        s.half_gap,
        prob,
        force,
        s.carrot_points,
    )


def windows(
    clouds: np.ndarray,
    lows: np.ndarray,
    actions: np.ndarray,
    starts: np.ndarray,
    stops: np.ndarray,
    n_obs: int,
    horizon: int,
) -> PolicyData:
    """Training samples of every step of every demo: the last n_obs observations (the first repeated before the
    start) and the next `horizon` actions (zero deltas after the end: the tool held still)."""
    idx_obs, idx_act, valid = [], [], []
    for lo, hi in zip(starts, stops, strict=True):
        for s in range(lo, hi):
            idx_obs.append(np.clip(np.arange(s - n_obs + 1, s + 1), lo, None))
            a = np.arange(s, s + horizon)
            idx_act.append(np.minimum(a, hi - 1))
            valid.append(a < hi)
    io, ia, va = np.array(idx_obs), np.array(idx_act), np.array(valid)
    return PolicyData(clouds, lows, actions[ia] * va[..., None], io)


class PolicyAgent:
    """A trained policy acting in closed loop: the Policy callable of physics.policy_env.scrape.run_trial."""

    def __init__(
        self,
        policy: DiffusionPolicy,
        variant: PolicyVariant,
        inputs: Callable[..., StepInputs],
        field: ContactField | None,
        n_action: int,
        seed: int,
        record: tuple[int, ...] = (),
    ) -> None:
        """`record`: the control steps (0-based) whose cloud is kept in `frames`, the cloud the policy was fed
        (the report's SCField panels); keeping it changes no action."""
        self.policy, self.variant, self.inputs, self.field = policy, variant, inputs, field
        self.n_action = n_action
        self.g = torch.Generator().manual_seed(seed)
        n_obs = policy.net.cfg.n_obs
        self.clouds: deque[np.ndarray] = deque(maxlen=n_obs)
        self.lows: deque[np.ndarray] = deque(maxlen=n_obs)
        self.queue: list[np.ndarray] = []
        self.record = frozenset(record)
        self.step = 0
        self.frames: dict[int, np.ndarray] = {}

    def __call__(self, obs: object, priv: object) -> np.ndarray:
        view = step_view(self.variant, self.inputs(obs, priv), self.field)
        c, d = cloud(self.variant, view), low_dim(view)
        if self.step in self.record:
            self.frames[self.step] = c  # nothing writes to a step's cloud after this
        self.step += 1
        if not self.clouds:  # the first observation stands in for the ones before the start, as in training
            self.clouds.extend([c] * self.clouds.maxlen)
            self.lows.extend([d] * self.lows.maxlen)
        else:
            self.clouds.append(c)
            self.lows.append(d)
        if not self.queue:
            chunk = self.policy.sample(np.stack(self.clouds)[None], np.stack(self.lows)[None], self.g)[0]
            self.queue = list(chunk[: self.n_action])
        return self.queue.pop(0)
