"""`scf loop record / show`: the diagnose loop's steps side by side (docs/closing-the-gap.md).

`record STEP` keeps, in loop.json at the project root, what the current artifacts say at this step: the
diagnosis (held-out marker RMSE, floor, accepted effects, remedies), the model's sensor effects, the
remedies on and the training seed, and the per-frame contact counts of sim-only and aligned on the
evaluation splits. Recorded again at another `train.seed`, a step gains a run (a seed repeat). `show`
prints the steps with episode-bootstrap intervals and the share of sim-only's gap to aligned (at the first
step) each step recovers; the report stage draws the same as its before/after panel.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from pipeline.cli import err, out, user_errors
from pipeline.errors import UserError
from report.loop import (
    LOOP as LOOP_FILE,
)
from report.loop import (
    SPLITS,
    VARIANTS,
    grouped,
    markdown,
    step_table,
    train_seed,
)
from report.loop import (
    load_loop as _load_loop,
)

if TYPE_CHECKING:
    from schemas.params import Params

loop_app = typer.Typer(help="The diagnose loop's steps: marker RMSE and contact F1, before and after.")

LOOP = Path(LOOP_FILE)


def dump_loop(doc: dict[str, Any]) -> str:
    """One line per step: a loop file stays small and its diffs say which step changed."""
    steps = ",\n".join(json.dumps(s, sort_keys=True, separators=(",", ":")) for s in doc["steps"])
    return '{"steps": [\n' + steps + "\n]}\n" if doc["steps"] else '{"steps": []}\n'


def load_loop(path: Path) -> dict[str, Any]:
    try:
        return _load_loop(path)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def current_step(name: str, note: str, root: Path, params_path: Path | None = None) -> dict[str, Any]:
    """The step `name` from the artifacts and params.yaml (or `params_path`) under `root`."""
    import numpy as np
    import zarr

    from pipeline.params import load_params

    diag_path, frames_path = root / "artifacts/diagnose/diagnose.json", root / "artifacts/eval/frames.zarr"
    for p in (diag_path, frames_path):
        if not p.exists():
            raise UserError(f"{p}: missing; run the pipeline (`scf run`) before recording a step")
    d = json.loads(diag_path.read_text())
    g = zarr.open_group(str(frames_path), mode="r")
    if "counts" not in g:
        raise UserError(f"{frames_path}: written before per-frame counts were kept; rerun `scf run stage evaluate`")
    split_names, variant_names = list(g.attrs["split_names"]), list(g.attrs["variant_names"])
    split, variant, frame, episode, counts = (g[k][:] for k in ("split", "variant", "frame", "episode", "counts"))
    frames: dict[str, dict[str, Any]] = {}
    for s in SPLITS:
        for v in VARIANTS:
            if s in split_names and v in variant_names and s != "sim":  # the loop's claim is on the real splits
                rows = (split == split_names.index(s)) & (variant == variant_names.index(v))
                rows &= np.isfinite(counts).all(axis=1)  # a frame without a valid pseudo-label, where no oracle
                if rows.any():
                    frames.setdefault(s, {})[v] = {
                        "frame": frame[rows].tolist(),
                        "episode": episode[rows].tolist(),
                        "counts": np.asarray(counts[rows]).astype(int).tolist(),
                    }
    params = load_params(params_path or root / "params.yaml")
    return {
        "name": name,
        "note": note,
        "diagnose": {
            "heldout_rmse": d["heldout_rmse"],
            "accepted": d["accepted"],
            "remedies": {k: d[k].get("remedy", {}) for k in ("rest", "in_hand_drift", "geometry") if k in d},
        },
        "model": {
            "effects": [e.name for e in params.sensor.effects],
            "in_hand_drift": params.replay.in_hand_drift,
            "tactile_reference": params.train.tactile_reference,
            "tactile_calibration": params.train.tactile_calibration,
            "train_seed": params.train.seed,
            "geometry": params.train.geometry.model_dump(mode="json"),
        },
        "frames": frames,
    }


@loop_app.command("record")
@user_errors
def loop_record_cmd(
    step: Annotated[str, typer.Argument(help="the step's name, e.g. 0-baseline, 1-effects")],
    note: Annotated[str, typer.Option(help="what changed at this step")] = "",
    loop: Annotated[Path, typer.Option("--loop", help="the loop file")] = LOOP,
) -> None:
    """Record the current artifacts as a step of the loop. A step of the same name and training seed
    (train.seed) is replaced; at another seed the run is added to the step, a seed repeat."""
    new = current_step(step, note, Path.cwd())
    steps = record_step(loop, new)
    runs = sum(s["name"] == step for s in steps)
    out.print(
        f"[green]recorded[/] step {step} at train.seed {train_seed(new)} in {loop} ({runs} run(s) of this "
        f"step, {len(grouped(steps))} steps); `scf loop show` compares them"
    )


#: what a seed repeat reruns: the loop's two models (aligned starts from sim-only) and the evaluation
REPEAT_STAGES = ("train@sim-only", "train@aligned", "evaluate")


def record_step(loop: Path, new: dict[str, Any]) -> list[dict[str, Any]]:
    """`new` into the loop file, replacing a record of its name and seed; returns the file's records."""
    from pipeline.files import write_atomic

    doc = load_loop(loop)
    key = (new["name"], train_seed(new))
    others = [s for s in doc["steps"] if s["name"] == new["name"] and train_seed(s) != key[1]]
    if others and _state(others[0]) != _state(new):
        raise UserError(
            f"step {new['name']}: expected the workspace in the state its runs at train.seed "
            f"{sorted(train_seed(s) for s in others)} were recorded in (effects, remedies, training params and "
            f"diagnosis), found {_state(new)} against {_state(others[0])}: a run of a step must be made in that "
            "step's state; record it under a new step name, or bring the workspace back first"
        )
    at = [i for i, s in enumerate(doc["steps"]) if (s["name"], train_seed(s)) == key]
    if at:  # in place: re-recording the first step keeps it the baseline
        doc["steps"] = [s for i, s in enumerate(doc["steps"]) if i not in at[1:]]
        doc["steps"][at[0]] = new
    else:
        doc["steps"].append(new)
    write_atomic(loop, dump_loop(doc))
    return doc["steps"]


@loop_app.command("repeat")
@user_errors
def loop_repeat_cmd(
    step: Annotated[str, typer.Argument(help="a recorded step, whose current artifacts these runs repeat")],
    seed: Annotated[list[int], typer.Option("--seed", help="a training seed (train.seed) to add; repeatable")],
    loop: Annotated[Path, typer.Option("--loop", help="the loop file")] = LOOP,
    restore: Annotated[bool, typer.Option(help="`dvc checkout` the rerun stages' outputs afterwards")] = True,
) -> None:
    """Repeat a step at other training seeds: retrain sim-only and aligned and evaluate at each seed (the same
    data, other initial weights, augmentations and batch order), record each run, then restore the workspace's
    outputs from the DVC cache. One run after another, one core each (a bench-scale pair: about 7 min)."""
    records = load_loop(loop)["steps"]
    recorded = [s for s in records if s["name"] == step]
    if not recorded:
        names = sorted({s["name"] for s in records})
        raise UserError(
            f"step: expected a step recorded in {loop} ({', '.join(names) or 'none yet'}), "
            f"found {step!r}; `scf loop record {step}` first"
        )
    check_state(step, recorded[0])
    repeat_runs(step, seed, loop, restore)


def check_state(step: str, record: dict[str, Any]) -> None:
    """UserError unless the workspace is in the state `record` (a run of `step`) was recorded in."""
    here = _state(current_step(step, "", Path.cwd()))
    if here != _state(record):
        raise UserError(
            f"step {step}: expected the workspace in the step's state (its effects, remedies, training "
            f"params and diagnosis as recorded), found {here} against {_state(record)}; bring the "
            f"workspace back to that step first"
        )


def repeat_runs(step: str, seeds: list[int], loop: Path, restore: bool) -> None:
    """Runs of `step` (in its state) at the training seeds `seeds`, each recorded in `loop`; the rerun stages'
    outputs restored from the DVC cache afterwards (with `restore`)."""
    import tempfile

    from pipeline.context import run_stage
    from pipeline.params import load_params

    params = load_params(Path("params.yaml"))
    for s in seeds:
        if not 0 <= s <= 99 or s == params.train.seed:
            raise UserError(
                f"--seed: expected a training seed in 0..99 other than params.yaml's "
                f"train.seed {params.train.seed}, found {s}"
            )
    with restoring(REPEAT_STAGES, restore, seeds[-1]), tempfile.TemporaryDirectory(prefix="scf-repeat-") as tmp:
        for s in seeds:
            path = seed_params(params, s, Path(tmp))
            for name in REPEAT_STAGES:
                out.print(f"[bold]{step}[/] train.seed {s}: {name}")
                run_stage(name, path)
            runs = sum(r["name"] == step for r in record_step(loop, current_step(step, "", Path.cwd(), path)))
            out.print(f"[green]recorded[/] step {step} at train.seed {s} ({runs} runs of this step)")


def seed_params(params: Params, seed: int, tmp: Path) -> Path:
    """A params file in `tmp` of `params` at train.seed `seed`: what a seed repeat's stages run at."""
    from pipeline.params import params_yaml

    doc = params.model_dump(mode="json")
    path = tmp / f"params-seed-{seed}.yaml"
    path.write_text(params_yaml({**doc, "train": {**doc["train"], "seed": seed}}))
    return path


@contextmanager
def restoring(stages: tuple[str, ...], restore: bool, last_seed: int) -> Iterator[None]:
    """Rerun `stages` inside; afterwards (and on a failure, best effort) their outputs back from the DVC cache,
    so the workspace is again what dvc.lock records, not the last seed's."""
    try:
        yield
    except BaseException:
        if restore and Path("dvc.lock").is_file():  # best effort: the failure itself is what the user sees
            try:
                _checkout(stages)
            except UserError as exc:
                err.print(f"[yellow]note:[/] {exc}")
        raise
    if not restore:
        return
    if Path("dvc.lock").is_file():
        _checkout(stages)
    else:
        out.print(
            f"[yellow]note:[/] no dvc.lock: {', '.join(stages)} keep train.seed {last_seed}'s outputs; "
            f"`scf run` reruns them at params.yaml's"
        )


#: the model keys a loop file written before they existed lacks, with the value every such run had
_LEGACY_MODEL = {"tactile_calibration": "scalar"}


def _state(record: dict[str, Any]) -> dict[str, Any]:
    """What makes a workspace a given step: the model's params (all but its training seed) and the diagnosis."""
    model = {**_LEGACY_MODEL, **{k: v for k, v in record["model"].items() if k != "train_seed"}}
    return {"model": model, "heldout_rmse": record["diagnose"]["heldout_rmse"]}


def _checkout(stages: tuple[str, ...]) -> None:
    """The workspace's outputs of `stages` back from the DVC cache, as dvc.lock records them."""
    import subprocess

    from pipeline.cli import _env, _tool

    try:
        res = subprocess.run([_tool("dvc"), "checkout", "--force", *stages], capture_output=True, text=True, env=_env())
    except OSError as exc:
        raise UserError(
            f"dvc checkout {' '.join(stages)}: expected dvc to run, found {exc}; `scf run` reruns those stages"
        ) from None
    if res.returncode != 0:
        raise UserError(
            f"dvc checkout {' '.join(stages)}: expected the workspace's outputs restored, found exit "
            f"{res.returncode}: {res.stderr.strip()[-400:]}; `scf run` reruns those stages"
        )
    out.print(f"restored {', '.join(stages)} from the DVC cache (dvc.lock's outputs)")


@loop_app.command("show")
@user_errors
def loop_show_cmd(
    loop: Annotated[Path, typer.Option("--loop", help="the loop file")] = LOOP,
    as_markdown: Annotated[bool, typer.Option("--markdown", help="print a markdown table")] = False,
) -> None:
    """The steps: marker RMSE, sim-only and aligned contact F1 with intervals, sim-only's recovery of its gap."""
    steps = load_loop(loop)["steps"]
    if not steps:
        raise UserError(f"{loop}: no steps yet; `scf loop record NAME` after a run")
    lines = markdown(step_table(steps))
    if as_markdown:
        print("\n".join(lines))
        return
    out.print(rich_table(lines))


def rich_table(lines: list[str]) -> Table:
    """A markdown table's lines (report.loop.markdown) as a rich table for the terminal."""
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    table = Table(show_header=True)
    for col in cells[0]:
        table.add_column(col, overflow="fold")
    for row in cells[2:]:
        table.add_row(*row)
    return table
