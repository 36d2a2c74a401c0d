"""`scf loop run`: the diagnose loop as one command (docs/closing-the-gap.md "The loop in one command").

What a careful user does by hand, step by step: the pipeline run and recorded (step 0, unless loop.json has
steps already), then, as long as diagnose finds something new and the step limit allows, every effect it
accepts added (`scf effects add`) and every remedy it sizes applied (`scf effects remedies --apply`), the
pipeline rerun (`scf run`'s scheduler) and the step recorded (`scf loop record`) at each training seed asked
for (`scf loop repeat` for the seeds other than params.yaml's train.seed). When diagnose accepts nothing new,
the best near-miss it lists can be tried as a step of its own, kept only if it lowers the held-out marker
error and improves the contact field (learning/loop_plan.py says how); a near-miss that does not is undone.

The loop is pre-registered by its params: which step comes next is read off the diagnosis alone (its
accepted effects, sized remedies and near-misses), never off a contact score; the scores decide only whether
a near-miss trial is kept. A workspace that is not at loop.json's last step is refused, and a step that fails
(or a near-miss that is dropped) puts back params.yaml, loop.json and dvc.lock as they were and checks the
stages' outputs out of the DVC cache, so the workspace is again at the last recorded step.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from commands.loop import LOOP, _checkout, check_state, current_step, load_loop, loop_app, record_step, repeat_runs
from learning.loop_plan import Diagnosis, Score, Step, Workspace, keep_near_miss, next_step
from pipeline.cli import out, user_errors
from pipeline.errors import UserError
from report.loop import grouped, markdown, step_table

PARAMS, LOCK = Path("params.yaml"), Path("dvc.lock")
DIAGNOSIS = Path("artifacts/diagnose/diagnose.json")
#: what the run writes beside the report: its steps' log and the loop's figure (offline HTML)
RUN_LOG, FIGURE = Path("artifacts/loop-run.json"), Path("artifacts/loop-run.html")
#: the stages a recorded step may leave stale: the report reads loop.json, which recording a step changes
READS_THE_LOOP = {"report"}
DEFAULT_MAX_STEPS = 4


class StageFailed(UserError):
    """A stage of the step's pipeline run failed: its own output says why; the workspace was put back."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.exit_code = code


@dataclass(frozen=True)
class Logged:
    """One step of the run as the terminal and artifacts/loop-run.json show it."""

    name: str
    kind: str
    changes: str
    kept: bool
    why: str


def run_dag() -> None:
    """The stale stages of the DAG, side by side on the usable cores (`scf run`)."""
    from pipeline import scheduler
    from pipeline.cli import reproduce

    code = reproduce([], False, scheduler.usable_cores())
    if code != 0:
        raise StageFailed(f"scf run: expected every stage to succeed, found exit {code} (its output above)", code)


def stale_stages() -> list[str]:
    """The stages whose outputs dvc.lock does not describe (what `scf run` would rerun)."""
    from pipeline import scheduler
    from pipeline.cli import _env, _tool

    todo, _, _ = scheduler.plan([], False, _tool("dvc"), _env())
    return sorted(todo)


class Guard:
    """The files a step may change, as they were before it; `restore` puts them back."""

    def __init__(self, paths: tuple[Path, ...]) -> None:
        self.saved = {p: (p.read_bytes() if p.is_file() else None) for p in paths}

    def restore(self) -> None:
        from pipeline.files import write_atomic

        for path, data in self.saved.items():
            if data is None:
                path.unlink(missing_ok=True)
            else:
                write_atomic(path, data)
        if LOCK in self.saved and LOCK.is_file():  # the outputs dvc.lock now records again, from the cache
            from pipeline.registry import stage_names

            _checkout(tuple(stage_names()))


@contextmanager
def guarded(paths: tuple[Path, ...]) -> Iterator[Guard]:
    """A step inside: on any failure `paths` back as they were (with dvc.lock among them, the outputs checked
    out to match), and the failure raised, so the workspace is at the last recorded step."""
    guard = Guard(paths)
    try:
        yield guard
    except BaseException:
        try:
            guard.restore()
            out.print(f"[yellow]restored[/] {', '.join(map(str, paths))}: the workspace is at the last recorded step")
        except UserError as exc:  # best effort: the step's own failure is what the user must see
            out.print(f"[yellow]note:[/] {exc}")
        raise


def diagnosis() -> Diagnosis:
    from commands.effects_edit import remedies_from

    if not DIAGNOSIS.is_file():
        raise UserError(f"{DIAGNOSIS}: missing after the pipeline run; is the diagnose stage in dvc.yaml?")
    doc = json.loads(DIAGNOSIS.read_text())
    remedies = {k: v for found in remedies_from(DIAGNOSIS).values() for k, v in found.items()}
    misses = tuple(m["name"] for m in doc.get("near_misses", []) if isinstance(m, dict))
    return Diagnosis(tuple(doc.get("accepted", [])), remedies, misses)


def workspace(keys: list[str], remedied: frozenset[str], tried: frozenset[str]) -> Workspace:
    """params.yaml's effects and the current value of each dotted param in `keys`."""
    from pipeline.params import load_params

    params = load_params(PARAMS)
    doc = params.model_dump(mode="json")
    values: dict[str, Any] = {}
    for key in keys:
        node: Any = doc
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        values[key] = node
    return Workspace(tuple(e.name for e in params.sensor.effects), values, remedied, tried)


def apply(step: Step) -> None:
    """The step's effects on (with diagnose's fitted params) and its remedies set in params.yaml."""
    from commands.effects import add_from_diagnosis
    from commands.effects_edit import set_params

    for name in step.effects:
        what, _ = add_from_diagnosis(name, DIAGNOSIS, PARAMS)
        out.print(f"[green]{what}[/] {name} in {PARAMS}:sensor.effects")
    if step.remedies:
        set_params(PARAMS, dict(step.remedies))
        out.print(f"[green]applied[/] {', '.join(f'{k}={v}' for k, v in step.remedies.items())} in {PARAMS}")


def record(name: str, note: str, seeds: list[int], loop: Path) -> None:
    """The workspace's artifacts as step `name` at params.yaml's seed, then its runs at the other seeds."""
    from pipeline.params import load_params

    record_step(loop, current_step(name, note, Path.cwd()))
    others = [s for s in seeds if s != load_params(PARAMS).train.seed]
    if others:
        repeat_runs(name, others, loop, restore=True)
    out.print(f"[green]recorded[/] step {name} at train.seed {', '.join(map(str, seeds))}")


def scores(loop: Path, before: str, after: str) -> tuple[Score, Score]:
    """The two steps' held-out RMSE and real-scraper F1s (means over the seeds both have), for the keep rule."""
    records = [r for r in load_loop(loop)["steps"] if r["name"] in (before, after)]
    rows = step_table(records)

    def score(row: dict[str, Any]) -> Score:
        f1 = row.get("real_scraper", {})
        return Score(
            row["rmse"]["model"],
            f1["sim-only"]["f1"] if f1 else None,
            f1["aligned"]["f1"] if f1 else None,
        )

    by_name = {r["step"]: r for r in rows}
    return score(by_name[before]), score(by_name[after])


def check_seeds(seeds: list[int]) -> list[int]:
    from pipeline.params import load_params

    own = load_params(PARAMS).train.seed
    if not seeds:
        return [own]
    if own not in seeds:
        raise UserError(
            f"--seed: expected params.yaml's train.seed {own} among the seeds (the pipeline's run of every "
            f"step is at it), found {sorted(set(seeds))}"
        )
    return [own, *sorted(set(seeds) - {own})]


def check_resumable(loop: Path) -> str | None:
    """The last recorded step's name when the workspace is at it (None: no step yet); else UserError."""
    groups = grouped(load_loop(loop)["steps"])
    if not groups:
        return None
    last = groups[-1][0]
    check_state(last["name"], last)
    stale = [s for s in stale_stages() if s not in READS_THE_LOOP]
    if stale:
        raise UserError(
            f"step {last['name']}: expected the workspace's outputs to be those dvc.lock records (the last "
            f"recorded step), found stale: {', '.join(stale)}; bring the workspace back to that step first"
        )
    return str(last["name"])


def run_loop(loop: Path, max_steps: int, seeds: list[int], try_near_misses: bool) -> tuple[list[Logged], str]:
    """The loop from the workspace's state; (its steps, why it stopped)."""
    last = check_resumable(loop)
    index = len(grouped(load_loop(loop)["steps"]))
    log: list[Logged] = []
    if last is None:
        last = "0-start"
        with guarded((loop,)):  # step 0 changes no params: the stages that ran are valid and stay
            run_dag()
            record(last, "the workspace's params as they were", seeds, loop)
        log.append(Logged(last, "start", "-", True, "step 0"))
        index = 1
    remedied: frozenset[str] = frozenset()
    tried: frozenset[str] = frozenset()
    taken = 0
    while True:
        diag = diagnosis()
        step = next_step(diag, workspace(list(diag.remedies), remedied, tried), taken, max_steps, try_near_misses)
        if isinstance(step, str):
            return log, step
        name = step.name(index)
        out.rule(f"step {name}: {step.note()}")
        with guarded((PARAMS, loop, LOCK)) as guard:
            apply(step)
            run_dag()
            record(name, step.note(), seeds, loop)
            kept, why = True, "diagnose's findings"
            if step.kind == "near-miss":
                kept, why = keep_near_miss(*scores(loop, last, name))
                if not kept:
                    guard.restore()
                    out.print(f"[yellow]dropped[/] {name} ({why}): undone, the workspace is at {last} again")
        log.append(Logged(name, step.kind, step.note(), kept, why))
        taken += 1
        remedied |= set(step.remedies)
        if kept:
            index, last = index + 1, name
        else:
            tried |= set(step.effects)


def report(loop: Path, log: list[Logged], stop: str) -> None:
    """The loop table and the run's steps in the terminal; the run's log and the loop's figure under artifacts/."""
    from commands.loop import rich_table
    from report.figures import loop_figure
    from report.html import standalone_html

    rows = step_table(load_loop(loop)["steps"])
    out.print(rich_table(markdown(rows)))
    table = Table(show_header=True, title=f"this run: stopped ({stop})")
    for col in ("step", "kind", "changes", "kept", "why"):
        table.add_column(col, overflow="fold")
    for s in log:
        table.add_row(s.name, s.kind, s.changes, "yes" if s.kept else "no (undone)", s.why)
    out.print(table)
    RUN_LOG.parent.mkdir(parents=True, exist_ok=True)
    RUN_LOG.write_text(json.dumps({"stopped": stop, "steps": [asdict(s) for s in log]}, indent=1) + "\n")
    FIGURE.write_text(standalone_html(loop_figure(rows), "the diagnose loop"))
    out.print(f"log: {RUN_LOG}; figure: {FIGURE}; the report's panel draws loop.json")


@loop_app.command("run")
@user_errors
def loop_run_cmd(
    max_steps: Annotated[
        int, typer.Option("--max-steps", help="the most steps after step 0, near-miss trials included")
    ] = DEFAULT_MAX_STEPS,
    seed: Annotated[
        list[int] | None,
        typer.Option("--seed", help="a training seed every step is run at (repeatable; default: train.seed)"),
    ] = None,
    try_near_misses: Annotated[
        bool, typer.Option(help="when diagnose accepts nothing new, try its best near-miss as a step")
    ] = True,
    loop: Annotated[Path, typer.Option("--loop", help="the loop file")] = LOOP,
) -> None:
    """The diagnose loop as one command: record, diagnose, add what diagnose accepts and apply the remedies it
    sizes, retrain, record, until diagnose finds nothing new or --max-steps; every step at the --seed seeds."""
    if max_steps < 0:
        raise UserError(f"--max-steps: expected a number of steps >= 0, found {max_steps}")
    if not Path("dvc.yaml").is_file():
        raise UserError("dvc.yaml not found: run from the repository root (or `scf dvc sync` to create it)")
    seeds = check_seeds(list(seed or []))
    log, stop = run_loop(loop, max_steps, seeds, try_near_misses)
    run_dag()  # the report, which reads loop.json, with the last step in its panel
    report(loop, log, stop)
