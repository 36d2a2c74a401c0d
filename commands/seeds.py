"""`scf seeds run / report`: the benchmark at several training seeds, and its tables over them (docs/benchmark.md).

`run --seed S ...` retrains every variant at train.seed S (the same data: other initial weights, augmentations
and batch order) and reruns evaluate, keeps that run's frames.zarr and metrics.json under RUNS/seed-S/ with a
run.json (the seed, the commit, the params file and its contents), and restores the workspace's outputs from
the DVC cache afterwards (as `scf loop repeat`); a seed the workspace's outputs already are (params.yaml at
that seed, and DVC finds the stages unchanged: the run `scf run --params` made) is kept without retraining.
`report` reads the runs and writes the tables: per split every variant's F1 and force nMSE as mean ± SD over
the seeds with their range, and every ordering of the paper judged over seeds × episodes (learning/seed_runs.py,
docs/decisions.md #53), into docs/benchmark.md between its marker comments and/or a file. Runs that scored
other frames, or were made at another commit or other params (train.seed aside), are refused: their spread
would not be the training's.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from commands import git_state
from pipeline.cli import out, user_errors
from pipeline.errors import UserError
from schemas.variants import INIT_FROM, VARIANTS

if TYPE_CHECKING:
    from schemas.params import Params

seeds_app = typer.Typer(help="The benchmark at several training seeds: run them, and the tables over them.")

RUNS = Path("artifacts/bench-seeds")
DOCS = Path("docs/benchmark.md")
#: every trained variant, a variant after the one it starts from, then the evaluation
STAGES = (*(f"train@{v}" for v in sorted(VARIANTS, key=lambda v: v in INIT_FROM)), "evaluate")
EVAL_FRAMES, EVAL_METRICS = Path("artifacts/eval/frames.zarr"), Path("artifacts/eval/metrics.json")


def _without_seed(params: dict[str, Any]) -> dict[str, Any]:
    return {**params, "train": {k: v for k, v in params["train"].items() if k != "seed"}}


def same_setup(ref_name: str, ref: Mapping[str, Any], name: str, meta: Mapping[str, Any]) -> None:
    """A run (its run.json) made at the reference run's commit and params, train.seed aside; else UserError."""
    for field, want, got in (
        ("commit", ref["commit"], meta["commit"]),
        ("params (train.seed aside)", _without_seed(ref["params"]), _without_seed(meta["params"])),
    ):
        if want != got:
            shown = (want, got) if field == "commit" else (ref["params_file"], meta["params_file"])
            raise UserError(
                f"{name}: {field}: expected {ref_name}'s ({shown[0]}), found another ({shown[1]}); run the "
                "seeds at one commit and params (another --runs keeps them apart)"
            )


def load_runs(runs: Path) -> dict[int, tuple[dict[str, Any], dict[str, Any]]]:
    """{seed: (run.json, split runs)} of the runs under `runs`, in seed order; every run's frames, commit and
    params (train.seed aside) checked against the first's."""
    import zarr

    from learning.seed_runs import NEEDED, OPTIONAL, check_same_frames, split_runs

    dirs = sorted(runs.glob("seed-*/run.json")) if runs.is_dir() else []
    if not dirs:
        raise UserError(f"{runs}: expected runs (seed-S/run.json), found none; `scf seeds run --seed S` first")
    loaded: dict[int, tuple[dict[str, Any], dict[str, Any]]] = {}
    for path in dirs:
        meta = json.loads(path.read_text())
        frames = path.parent / "frames.zarr"
        g = zarr.open_group(str(frames), mode="r")
        if missing := [k for k in NEEDED if k not in g]:
            raise UserError(
                f"{frames}: expected the rows {', '.join(NEEDED)} (eval_frames version 2), found "
                f"{', '.join(missing)} missing; rerun it with `scf seeds run --seed {meta['seed']}`"
            )
        rows = {k: g[k][:] for k in (*NEEDED, *OPTIONAL) if k in g}
        try:
            scored = split_runs(rows, list(g.attrs["split_names"]), list(g.attrs["variant_names"]))
        except ValueError as exc:
            raise UserError(f"{frames}: {exc}") from None
        loaded[int(meta["seed"])] = (meta, scored)
    loaded = dict(sorted(loaded.items()))
    first_seed, (first, _) = next(iter(loaded.items()))
    for seed, (meta, _) in loaded.items():
        same_setup(f"seed-{first_seed}", first, f"{runs}/seed-{seed}", meta)
    try:
        check_same_frames({f"{runs}/seed-{s}": r for s, (_, r) in loaded.items()})
    except ValueError as exc:
        raise UserError(str(exc)) from None
    return loaded


@seeds_app.command("run")
@user_errors
def seeds_run_cmd(
    seed: Annotated[list[int], typer.Option("--seed", help="a training seed (train.seed) to run; repeatable")],
    params_file: Annotated[Path, typer.Option("--params", "-p", help="the params the runs are made at")] = Path(
        "params.yaml"
    ),
    runs: Annotated[Path, typer.Option("--runs", help="where each seed's run is kept (seed-S/)")] = RUNS,
    restore: Annotated[bool, typer.Option(help="`dvc checkout` the rerun stages' outputs afterwards")] = True,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", help="stages side by side (default: the usable cores; 1: in turn)")
    ] = None,
) -> None:
    """Retrain every variant and evaluate at each training seed, keeping each run under RUNS/seed-S/, then
    restore the workspace. The workspace's data artifacts must be those of --params (`scf run --params ...`
    first): only training and evaluation rerun. A run whose frames differ from the kept runs' is refused."""
    import tempfile

    from commands.loop import restoring, seed_params
    from pipeline import scheduler
    from pipeline.cli import _env
    from pipeline.params import load_params

    if not params_file.is_file():
        raise UserError(f"--params: expected a params file, found no {params_file}")
    if len(set(seed)) != len(seed) or any(not 0 <= s <= 99 for s in seed):
        raise UserError(f"--seed: expected distinct training seeds in 0..99, found {seed}")
    jobs = scheduler.usable_cores() if jobs is None else jobs
    if jobs < 1:
        raise UserError(f"--jobs: expected a number of stages >= 1, found {jobs}")
    params = load_params(params_file)
    commit = git_state.commit()
    graph = scheduler.upstream(STAGES)  # the variants that start from another wait for it; evaluate for all
    if list(runs.glob("seed-*/run.json")):  # refused before the hours of training, not after
        kept_seed, (kept, _) = next(iter(load_runs(runs).items()))
        here = {"commit": commit, "params_file": str(params_file), "params": params.model_dump(mode="json")}
        same_setup(f"{runs}/seed-{kept_seed}", kept, "this run", here)
    with restoring(STAGES, restore, seed[-1]), tempfile.TemporaryDirectory(prefix="scf-seeds-") as tmp:
        for s in seed:
            path = seed_params(params, s, Path(tmp))
            if _workspace_is(load_params(path)):
                out.print(f"[bold]train.seed {s}[/]: the workspace's {', '.join(STAGES)} are this run (dvc.lock): kept")
                _keep(runs, s, commit, params_file, path)
                continue
            out.print(f"[bold]train.seed {s}[/]: {', '.join(STAGES)} ({jobs} side by side)")
            code = scheduler.run_parallel(
                set(STAGES),
                graph,
                scheduler.critical_order(STAGES, graph),
                jobs,
                scheduler.scf_stage_runner(_env(), path),
                None,  # a seed's outputs are not dvc.lock's: restored from the cache afterwards
                _env(),
                lambda text: out.print(text, markup=False, highlight=False, soft_wrap=True),
            )
            if code != 0:
                raise UserError(f"train.seed {s}: a stage failed (exit {code}); its output is above")
            _keep(runs, s, commit, params_file, path)


def _workspace_is(params: Params) -> bool:
    """Whether the workspace's training and evaluation outputs are already the run at `params`: params.yaml is
    them and DVC finds those stages unchanged, so the run `scf run` made is kept instead of trained again."""
    from pipeline import scheduler
    from pipeline.cli import _env, _tool
    from pipeline.params import load_params

    here = Path("params.yaml")
    if not (here.is_file() and Path("dvc.lock").is_file()) or load_params(here) != params:
        return False
    return not scheduler.dvc_changed(_tool("dvc"), _env(), STAGES)


def _keep(runs: Path, s: int, commit: str, params_file: Path, path: Path) -> None:
    """The workspace's evaluation kept as train.seed `s`'s run, or refused (and not kept) where its frames or
    setup differ from the runs already kept."""
    from pipeline.params import load_params

    keep = runs / f"seed-{s}"
    if keep.exists():
        shutil.rmtree(keep)
    keep.mkdir(parents=True)
    shutil.copytree(EVAL_FRAMES, keep / "frames.zarr")
    shutil.copy2(EVAL_METRICS, keep / "metrics.json")
    meta = {
        "seed": s,
        "commit": commit,
        "params_file": str(params_file),
        "params": load_params(path).model_dump(mode="json"),
    }
    (keep / "run.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    try:  # refused now, not after the remaining seeds' hours; the runs kept stay one comparable set
        loaded = load_runs(runs)
    except UserError as exc:
        shutil.rmtree(keep)
        raise UserError(f"{exc} (train.seed {s}'s run not kept)") from None
    out.print(f"[green]kept[/] train.seed {s} in {keep} ({len(loaded)} runs in {runs})")


@seeds_app.command("report")
@user_errors
def seeds_report_cmd(
    runs: Annotated[Path, typer.Option("--runs", help="the runs `scf seeds run` kept")] = RUNS,
    into: Annotated[
        list[Path] | None,
        typer.Option("--into", help="a markdown file whose marker comments enclose the tables; repeatable"),
    ] = None,
    write: Annotated[Path | None, typer.Option("--out", help="also write the tables alone to this file")] = None,
    bootstrap_seed: Annotated[int, typer.Option(help="the bootstrap's random seed")] = 0,
) -> None:
    """The tables over the kept runs' seeds, into docs/benchmark.md's generated section (or the --into files)
    and/or --out; the draws and interval level are the runs' evaluate.bootstrap and evaluate.level."""
    from learning.seed_runs import judge_near_surface, judge_over_seeds, seed_summary
    from pipeline.files import write_atomic
    from report.seeds import replace_section, seeds_markdown

    loaded = load_runs(runs)
    meta = next(iter(loaded.values()))[0]
    split_runs = [r for _, r in loaded.values()]
    ev = meta["params"]["evaluate"]
    draws, level = int(ev["bootstrap"]), float(ev["level"])
    lines = seeds_markdown(
        seed_summary(split_runs),
        {k: r.truth for k, r in split_runs[0].items()},
        judge_over_seeds(split_runs, draws, bootstrap_seed, level),
        list(loaded),
        meta["commit"],
        meta["params_file"],
        draws,
        level,
        judge_near_surface(split_runs, draws, bootstrap_seed, level),
    )
    targets = [DOCS] if into is None and write is None else list(into or [])
    updated = {}
    for path in targets:  # every target checked before any is written
        if not path.is_file():
            raise UserError(f"--into: expected a markdown file, found no {path}")
        try:
            updated[path] = replace_section(path.read_text(), lines, str(path))
        except ValueError as exc:
            raise UserError(str(exc)) from None
    for path, text in updated.items():
        write_atomic(path, text)
        out.print(f"[green]wrote[/] the tables of {len(loaded)} seeds into {path}")
    if write is not None:
        write_atomic(write, "\n".join(lines) + "\n")
        out.print(f"[green]wrote[/] the tables of {len(loaded)} seeds to {write}")
