"""policy_fields: SCField inference frames per second in the closed-loop policy rollout, and the rest of a step.

The rollout (stages/rollout.py) runs, at every control step of a contact-field variant, the variant's model on the
rig's live view: `step_view(variant, StepInputs, ModelField)` places the scan at the recorded pose, builds the
model's input on the measured table (frame_inputs, environment points, the marker history, the indices) and runs
the network (learning.predict.predict, batch 1); `cloud` then lays the channels out per point (kind ‖ force ‖
prob ‖ parts for scfields). The inputs are the default pipeline's own: the first scraper of the `tools` stage,
scanned and put on its first rollout trial as the rollout draws them (the default world's rig and scene,
`item_rng(0, "rollout", stream)` of stages/rollout.py's RNG_STREAMS), under the rollout's torch thread count
(`policy.threads`).

Nothing is read from artifacts/: the contact-field model is the default architecture of `train@aligned` built
with torch seed 0, written to a scratch model directory by `ModelConfig.write` and opened by
`stages.train_policy.field_for`, as the rollout opens `models/aligned`; the diffusion policy is the default
`train-policy@scfields` network (torch seed 0) with normalisers fitted to one expert trial's windows. Untrained
weights time as trained ones do. The calibration's marker scale stands in as 1 / the world's gain error.

Rows (ratios measured in this run):
- `policy_fields[scfield]`: SCFields (frames) per second of `cloud(variant, step_view(variant, s, field))` on one
  live step `s` of the trial (mid-stroke, in contact) against the bare torch forward of the same network on the
  tensors that call prepares (`prepared`: the same composition, already collated; torch.inference_mode). The ratio
  is what our pre- and postprocessing cost beside the network; the JSON's `scfield.ms` splits it.
- `policy_fields[control step]`: control steps per second of the closed loop (run_trial: physics, the world's
  sensor and rig, the agent's SCField, cloud and action sampling) against SCFields per second of the same loop's
  field calls: ratio = the share of a control step spent in SCField inference (1 - ratio is the rest). The agent
  does all of its work every step but the trial executes the expert's action, so untrained weights cannot end the
  trial early (every repeat runs the same 40 steps over the same frames). The JSON's `step_ms` and `step_share`
  split a step into SCField inference, action sampling (DDIM, every n_action steps), the agent's other work
  (cloud, stacking), the physics (ClosedLoopScene.step), the rig (Rig.observe: the world's sensor chain) and
  the rest (scene setup, outcome).
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from bench._common import SEED, compare, measure, row, tool
from physics.calibration import MarkerCalibration

REPO = Path(__file__).resolve().parent.parent
VARIANT = "scfields"
CATEGORY = "scraper"
REPEATS = 2  # closed-loop trials timed after the untimed one that fits the normalisers (about 2-4 s each)


def write_model(directory: Path) -> None:
    """The default-architecture contact-field model of the scfields variant (train@aligned's network, torch seed 0,
    untrained) as train@aligned writes its model directory."""
    import torch

    from learning.model_dir import Cloud, ModelConfig
    from learning.pointnet2 import ContactFieldNet, NetConfig, count_parameters
    from learning.policy.features import POLICY_VARIANTS
    from learning.variants import VARIANTS
    from schemas.params import TrainParams

    train = TrainParams()
    variant = VARIANTS[str(POLICY_VARIANTS[VARIANT].field)]
    net = variant.net_config(NetConfig())
    with torch.random.fork_rng():
        torch.manual_seed(0)
        network = ContactFieldNet(net).eval()
    config = ModelConfig(
        variant=variant,
        net=net,
        threshold=0.5,
        force_gain={},
        parameters=count_parameters(network),
        device="cpu",
        cloud=Cloud(train.env_points, train.env_radius, train.tactile_reference),
    )
    directory.mkdir(parents=True, exist_ok=True)
    config.write(directory, network)


def prepared(field: Any, s: Any) -> Any:
    """The collated batch (learning.clouds.Batch) a ModelField feeds its network at step `s` (StepInputs): the
    composition of learning.predict.predict at batch 1, drawn from the field's generator."""
    from learning.clouds import Augment, collate, index_samples
    from learning.policy.agent import place
    from learning.samples import compose_sample, frame_inputs

    m = field.model
    points = place(s.scan_points, s.tool_pose)
    f = frame_inputs(
        points, field.mesh(s.table_z, s.carrot_points), s.half_gap, s.hand_pose, s.markers[: s.frame + 1], s.frame
    )
    sample = compose_sample(
        f, m.variant, field.rng, Augment.none(), field.env_points, field.env_radius, m.config.tactile_reference
    )
    return collate(index_samples([sample], m.net))


def bare_forward(network: Any, batch: Any) -> tuple[Any, Any]:
    """The raw call: the network's eval-mode forward on prepared tensors, (prob (1, N), force (1, N, 3))."""
    import torch

    with torch.inference_mode():
        return network(batch.xyz, batch.feats, batch.indices, batch.tactile)


class _Clock:
    """Wall seconds spent inside wrapped calls, per name (accumulated)."""

    def __init__(self) -> None:
        self.s: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.s[name] = self.s.get(name, 0.0) + time.perf_counter() - t0
                self.calls[name] = self.calls.get(name, 0) + 1

        return timed


@contextlib.contextmanager
def _timed_methods(clock: _Clock) -> Iterator[None]:
    """The scene's physics step and the rig's observation (the world's sensor chain), timed for the block."""
    from physics.policy_env.scene import ClosedLoopScene
    from physics.policy_env.scrape import Rig

    saved = ClosedLoopScene.step, Rig.observe
    ClosedLoopScene.step = clock.wrap("physics", saved[0])  # type: ignore[method-assign]
    Rig.observe = clock.wrap("rig", saved[1])  # type: ignore[method-assign]
    try:
        yield
    finally:
        ClosedLoopScene.step, Rig.observe = saved  # type: ignore[method-assign]


def run() -> dict[str, Any]:
    import torch

    from learning.policy.agent import PolicyAgent, step_view, windows
    from learning.policy.diffusion import DiffusionConfig, DiffusionPolicy, Normalizers
    from learning.policy.features import POLICY_VARIANTS, cloud, low_dim
    from learning.policy.network import PolicyNet
    from learning.policy.rollout import live_inputs
    from learning.train import torch_threads
    from physics.policy_env.scrape import ScrapeConfig, ScrapeExpert, draw_trial, edge_start, run_trial, table_plan
    from physics.rig import scan_tool
    from physics.tools import CATEGORIES
    from pipeline.runtime import item_rng
    from schemas.base import config_from
    from schemas.params import Params
    from schemas.params.tools import ToolsParams
    from stages.demos import policy_world
    from stages.rollout import RNG_STREAMS
    from stages.train_policy import field_for, net_config, scan_parts
    from stages.worlds import load_world

    params = Params()
    p = params.policy
    variant = POLICY_VARIANTS[VARIANT]
    scraper = tool(CATEGORY)
    index = CATEGORIES.index(CATEGORY) * ToolsParams().per_category  # its row in tools.zarr

    def rng(stream: str) -> np.random.Generator:  # item 0 of the rollout's stream: its first trial's draws
        return item_rng(SEED, "rollout", RNG_STREAMS[stream])

    with torch_threads(p.threads), tempfile.TemporaryDirectory(prefix="scf-bench-") as tmp:
        _, cfg, view, scan_model = policy_world(params.measure, p, REPO)
        task = config_from(ScrapeConfig, p.scrape)
        scan = scan_tool(scraper, scan_model, rng("scan"))
        table_z = float(table_plan(tuple(p.rollout.table_heights), p.rollout.seen_trials, rng("tables"))[0])
        trial = draw_trial(scraper, index, table_z, rng("trial"), cfg, task, view, scan.points)
        markers = MarkerCalibration(1.0 / load_world(params.measure.world, REPO).gain_error)
        inputs = live_inputs(trial, scan_parts(scan.part), scraper.grasp_half_gap, markers, None)
        write_model(Path(tmp) / "aligned")
        field = field_for(Path(tmp) / "aligned", rng("field"), params.train)

        # one untimed expert trial: its live steps (the observations the rollout's agent would see) fit the
        # policy's normalisers as train-policy fits them on demos, and warm every cache on the way
        steps: list[Any] = []
        expert = ScrapeExpert(task, trial.spec, edge_start(scraper, trial.spec))

        def record(obs: Any, priv: Any) -> np.ndarray:
            steps.append(inputs(obs, priv))
            return expert(priv)

        outcome = run_trial(scraper, trial, cfg, task, view, record)
        views = [step_view(variant, s, field) for s in steps]
        demo = windows(
            np.stack([cloud(variant, v) for v in views]),
            np.stack([low_dim(v) for v in views]),
            outcome.actions,
            np.array([0]),
            np.array([len(steps)]),
            p.network.n_obs,
            p.network.horizon,
        )
        with torch.random.fork_rng():
            torch.manual_seed(p.seed)
            net = PolicyNet(net_config(p, variant))
        policy = DiffusionPolicy(net, config_from(DiffusionConfig, p.diffusion), Normalizers.fit(demo))

        # 1. one live step's SCField, ours against the bare forward on the tensors it prepares
        contact = [i for i, s in enumerate(steps) if np.linalg.norm(outcome.force_path[s.frame]) > task.contact_force]
        k = contact[len(contact) // 2] if contact else len(steps) // 2  # mid-stroke, in contact
        s = steps[k]
        batch = prepared(field, s)
        network = field.model.network
        threads = torch.get_num_threads()
        t_prep = measure(lambda: prepared(field, s), repeats=3)  # the breakdown: composition and indices alone
        t_ours, t_raw = compare(
            lambda: cloud(variant, step_view(variant, s, field)), lambda: bare_forward(network, batch)
        )

        # 2. the closed loop: every control step's work, timed by part
        per_trial: list[dict[str, float]] = []
        n_steps: list[int] = []
        for _ in range(REPEATS):
            clock = _Clock()
            agent = PolicyAgent(
                policy, variant, inputs, clock.wrap("scfield", field), int(p.network.n_action), trial.seed
            )
            policy.sample = clock.wrap("sampling", DiffusionPolicy.sample.__get__(policy))  # type: ignore[method-assign]
            act = clock.wrap("agent", agent)
            trial_expert = ScrapeExpert(task, trial.spec, edge_start(scraper, trial.spec))

            def step(obs: Any, priv: Any, act: Callable[..., Any] = act, e: ScrapeExpert = trial_expert) -> np.ndarray:
                act(obs, priv)  # all of the agent's work; its (untrained) action is dropped
                return e(priv)

            with _timed_methods(clock):
                t0 = time.perf_counter()
                done = run_trial(scraper, trial, cfg, task, view, step)
                total = time.perf_counter() - t0
            del policy.sample  # the class's method again
            parts = {
                "scfield": clock.s["scfield"],
                "sampling": clock.s.get("sampling", 0.0),
                "agent_other": clock.s["agent"] - clock.s["scfield"] - clock.s.get("sampling", 0.0),
                "physics": clock.s["physics"],
                "rig": clock.s["rig"],
            }
            parts["rest"] = total - sum(parts.values())
            per_trial.append({"total": total, **parts, "sampling_calls": clock.calls.get("sampling", 0)})
            n_steps.append(done.steps)

    steps_per_trial = n_steps[0]
    med = {key: float(np.median([t[key] for t in per_trial])) for key in per_trial[0]}
    step_s = med["total"] / steps_per_trial
    field_s = med["scfield"] / steps_per_trial
    names = ("scfield", "sampling", "agent_other", "physics", "rig", "rest")
    rows = [
        row("policy_fields[scfield]", "frames/s", 1.0 / t_ours.wall, 1.0 / t_raw.wall),
        row("policy_fields[control step]", "steps/s", 1.0 / step_s, 1.0 / field_s),
    ]
    return {
        "rows": rows,
        "torch_threads": threads,
        "inputs": {
            "tool_index": index,
            "table_z": table_z,
            "trial_steps": steps_per_trial,
            "steps_each_repeat": n_steps,
            "step_timed": k,
            "frame_timed": int(s.frame),
            "cloud_shape": list(cloud(variant, step_view(variant, s, field)).shape),
            "model_points": list(batch.xyz.shape),
            "model_parameters": int(sum(x.numel() for x in network.parameters())),
            "policy_parameters": int(sum(x.numel() for x in policy.net.parameters())),
        },
        "scfield": {
            "ours": t_ours.as_dict(),
            "raw": t_raw.as_dict(),
            "prepare": t_prep.as_dict(),
            # ours = prepare (frame_inputs, environment points, indices, collation) + forward + the rest (predict's
            # per-call network.to / eval, the outputs to numpy, placing the scan, the cloud's channels)
            "ms": {
                "ours": 1e3 * t_ours.wall,
                "forward": 1e3 * t_raw.wall,
                "prepare": 1e3 * t_prep.wall,
                "rest": 1e3 * (t_ours.wall - t_raw.wall - t_prep.wall),
            },
        },
        "step_ms": {n: 1e3 * med[n] / steps_per_trial for n in names} | {"total": 1e3 * step_s},
        "step_share": {n: med[n] / med["total"] for n in names},
        "outside_scfield_share": 1.0 - med["scfield"] / med["total"],
        "sampling_calls_per_trial": med["sampling_calls"],
        "trials": per_trial,
        "note": (
            f"scfield: ours {1e3 * t_ours.wall:.1f} ms, bare forward {1e3 * t_raw.wall:.1f} ms, preparing the "
            f"tensors {1e3 * t_prep.wall:.1f} ms per step; "
            f"control step {1e3 * step_s:.1f} ms, of which "
            + ", ".join(f"{n} {100 * med[n] / med['total']:.0f} %" for n in names)
            + f" ({REPEATS} trials of {steps_per_trial} steps, medians)"
        ),
    }
