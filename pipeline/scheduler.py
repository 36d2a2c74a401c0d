"""`scf run --jobs N`: the DAG's stale stages, N at a time, each recorded in dvc.lock as `dvc repro` records it.

Why: `dvc repro` runs one stage at a time. On a small machine a train@ stage keeps two cores only ~75 % busy
(torch's second thread gains 1.5x), its Python start-up and sample building keep one, and DVC's bookkeeping
after every stage (2-3 s rewriting dvc.lock) keeps one while the next stage waits. Independent stages side by
side fill the cores, and the bookkeeping of finished stages runs beside the stages still working
(docs/decisions.md #36).

What runs is what `dvc repro` runs: the stages `dvc status` reports changed (every stage with --force) and
everything downstream of them. (`dvc repro` skips a downstream stage when its inputs came out byte-identical;
this reruns it: extra work, never a stale result.) Each stage is the command dvc.yaml gives it,
`scf run stage NAME`, in its own process; once it succeeds, `dvc commit --force NAME` records its deps,
params and outputs in dvc.lock and the cache, so `dvc status` and `dvc repro` see it done. The schedule
changes no byte: a stage's outputs are a function of its inputs and params alone (torch's thread count is a
param, `train.threads`, never the number of jobs).
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.errors import UserError
from pipeline.registry import get_stage, stage_names
from pipeline.runtime import WORKERS_ENV

#: starts a stage: (its name, the cores its own local pool may use) -> its process
Runner = Callable[[str, int], "subprocess.Popen[str]"]


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def upstream(names: Sequence[str]) -> dict[str, set[str]]:
    """For every stage, the stages among `names` whose outputs it reads (the DAG of dvc.yaml)."""
    producer = {}
    for name in names:
        stage = get_stage(name)
        producer.update({stage.path(key): name for key in stage.outputs})
    graph = {}
    for name in names:
        stage = get_stage(name)
        reads = [stage.path(k) for k in stage.inputs] + stage.every_variant_paths()
        reads += stage.built_on(stage.variant) if stage.variant else []
        graph[name] = {producer[p] for p in reads if p in producer}
    return graph


def needed(targets: Iterable[str], graph: Mapping[str, set[str]]) -> set[str]:
    """The targets and everything upstream of them."""
    todo, seen = list(targets), set()
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(graph[name])
    return seen


def downstream_closure(changed: Iterable[str], graph: Mapping[str, set[str]], within: set[str]) -> set[str]:
    """The changed stages and every stage of `within` that reads from one of them, transitively."""
    out = set(changed) & within
    grew = True
    while grew:
        more = {n for n in within - out if graph[n] & out}
        out |= more
        grew = bool(more)
    return out


def plan(
    targets: Sequence[str], force: bool, dvc: str, env: Mapping[str, str]
) -> tuple[set[str], dict[str, set[str]], list[str]]:
    """(stages to run, the DAG, the registry's order of the stages in scope): the targets and what they need
    (every stage without targets), of which the stale ones (all with force) and everything reading them."""
    names = stage_names()
    graph = upstream(names)
    within = needed(targets, graph) if targets else set(names)
    order = critical_order([n for n in names if n in within], graph)
    changed = set(order) if force else dvc_changed(dvc, env, order)
    return downstream_closure(changed, graph, within), graph, order


def critical_order(names: Sequence[str], graph: Mapping[str, set[str]]) -> list[str]:
    """`names` by the longest chain of stages that waits on each, longest first (ties in the given order).

    Ready stages start in this order: the head of a long chain first, a stage little waits on when a core
    is free anyway. In the registry's order the demo's diagnose (read by the report alone) took a core
    beside the first trainings, and the last training ran alone at the end; started after the trainings,
    it runs beside the last one (29 s less in a schedule of the demo's measured stage times,
    docs/decisions.md #47)."""
    within = set(names)
    readers: dict[str, list[str]] = {n: [] for n in names}
    for n in names:
        for u in graph[n] & within:
            readers[u].append(n)
    chain: dict[str, int] = {}

    def length(n: str) -> int:
        if n not in chain:
            chain[n] = 1 + max((length(r) for r in readers[n]), default=0)
        return chain[n]

    rank = {n: i for i, n in enumerate(names)}
    return sorted(names, key=lambda n: (-length(n), rank[n]))


def dvc_changed(dvc: str, env: Mapping[str, str], names: Sequence[str]) -> set[str]:
    """The stages `dvc status` reports changed (deps, params, outputs, or never run)."""
    res = subprocess.run([dvc, "status", "--json", *names], capture_output=True, text=True, env=dict(env))
    if res.returncode != 0:
        raise UserError(f"dvc status failed (exit {res.returncode}): {res.stderr.strip() or res.stdout.strip()}")
    try:
        report = json.loads(res.stdout or "{}")
    except json.JSONDecodeError as exc:
        raise UserError(f"dvc status --json: expected JSON, found {res.stdout[:200]!r}") from exc
    return {name for name in report if name in set(names)}


@dataclass
class _Committer:
    """`dvc commit` of finished stages, in a thread beside the running ones; what is queued together is
    committed in one DVC process."""

    dvc: str
    env: Mapping[str, str]
    jobs: queue.Queue[str | None] = field(default_factory=queue.Queue)
    failed: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.thread = threading.Thread(target=self._work, daemon=True)
        self.thread.start()

    def _work(self) -> None:
        while True:
            first = self.jobs.get()
            if first is None:
                return
            batch = [first]
            while not self.jobs.empty():
                nxt = self.jobs.get()
                if nxt is None:
                    self._commit(batch)
                    return
                batch.append(nxt)
            self._commit(batch)

    def _commit(self, names: list[str]) -> None:
        res = subprocess.run(
            [self.dvc, "commit", "--force", "--quiet", *names], capture_output=True, text=True, env=dict(self.env)
        )
        if res.returncode != 0:  # --quiet keeps DVC's own error to itself: ask again without it for the reason
            why = res.stderr.strip() or res.stdout.strip() or self._reason(names)
            self.failed.append(f"dvc commit {' '.join(names)}: {why}")

    def _reason(self, names: list[str]) -> str:
        res = subprocess.run(
            [self.dvc, "commit", "--force", *names], capture_output=True, text=True, env=dict(self.env)
        )
        lines = [ln for ln in (res.stderr + res.stdout).splitlines() if ln.startswith("ERROR")]
        return lines[0] if lines else f"exit {res.returncode}, no message"

    def close(self) -> None:
        self.jobs.put(None)
        self.thread.join()


@dataclass
class _Running:
    proc: subprocess.Popen[str]
    started: float
    output: list[str]
    reader: threading.Thread
    workers: int  # the cores it was given


def _start(name: str, run: Runner, workers: int) -> _Running:
    proc = run(name, workers)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout or ()), daemon=True)
    reader.start()
    return _Running(proc, time.perf_counter(), lines, reader, workers)


def run_parallel(
    todo: set[str],
    graph: Mapping[str, set[str]],
    order: Sequence[str],
    jobs: int,
    run: Runner,
    dvc: str | None,
    env: Mapping[str, str],
    log: Callable[[str], None],
    show: Callable[[str], None] | None = None,
) -> int:
    """Run `todo` in dependency order, up to `jobs` at once (ties in `order`), committing each to DVC as it ends
    (dvc None: no commit, for runs whose outputs are not dvc.lock's, e.g. a seed repeat's).
    A stage's output is logged when it ends (side by side, live lines would interleave); `show` gets a
    one-line summary of what is running, about once a second. Returns 0, or the exit code of the first
    stage that failed (nothing downstream of it starts)."""
    committer = _Committer(dvc, env) if dvc else None
    cores = usable_cores()
    done: set[str] = set()
    running: dict[str, _Running] = {}
    failed: tuple[str, int] | None = None
    shown = 0.0
    try:
        while True:
            ready = [
                n for n in order if n in todo and n not in done and n not in running and not (graph[n] & todo) - done
            ]
            # the cores not taken by the stages already running, shared by those starting now: a stage
            # started beside others maps in its own process instead of starting a pool for one core
            starting = min(jobs - len(running), len(ready)) if failed is None else 0
            workers = max(1, (cores - sum(j.workers for j in running.values())) // max(1, starting))
            while failed is None and ready and len(running) < jobs:
                name = ready.pop(0)
                log(f"Running stage '{name}':\n> scf run stage {name}")
                running[name] = _start(name, run, workers)
            if not running:
                break
            time.sleep(0.05)
            now = time.perf_counter()
            if show is not None and now - shown >= 1.0:
                shown = now
                show(
                    ", ".join(f"{n} {now - j.started:.0f} s" for n, j in running.items())
                    + f"  ({len(done)}/{len(todo)} done)"
                )
            for name, job in list(running.items()):
                code = job.proc.poll()
                if code is None:
                    continue
                job.reader.join()
                del running[name]
                seconds = time.perf_counter() - job.started
                log("".join(job.output).rstrip("\n"))
                if code == 0:
                    done.add(name)
                    if committer is not None:
                        committer.jobs.put(name)
                    log(f"done '{name}' in {seconds:.1f} s")
                elif failed is None:
                    failed = (name, code)
                    log(f"ERROR: stage '{name}' failed (exit {code}); waiting for the {len(running)} still running")
    except BaseException:
        for job in running.values():
            job.proc.terminate()
        raise
    finally:
        if committer is not None:
            committer.close()
    if committer is not None and committer.failed:
        raise UserError("; ".join(committer.failed))
    return failed[1] if failed else 0


def scf_stage_runner(env: Mapping[str, str], params: Path | None = None) -> Runner:
    """`scf run stage NAME` (the command dvc.yaml runs; `--params params` where given) as a child process, stdout
    and stderr merged."""
    scf = [sys.executable, "-m", "commands.cli"]
    extra = ["--params", str(params)] if params is not None else []

    def run(name: str, workers: int) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [*scf, "run", "stage", name, *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**env, WORKERS_ENV: str(workers)},
            cwd=Path.cwd(),
        )

    return run


def check_targets(targets: Sequence[str]) -> None:
    known = set(stage_names())
    bad = [t for t in targets if t not in known]
    if bad:
        raise UserError(f"--stage: expected one of {', '.join(stage_names())}, found {', '.join(bad)}")
