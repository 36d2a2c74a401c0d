"""`scf run --jobs N`'s scheduler: what runs (the stale stages and what reads them), in what order, how many at
once, and what a failure stops. Stages here are tiny child processes; DVC's part is tested in
tests/integration/test_dvc_repro.py."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline import scheduler
from pipeline.registry import stage_names

# a diamond with a tail: a -> (b, c) -> d, and e alone
GRAPH = {"a": set(), "b": {"a"}, "c": {"a"}, "d": {"b", "c"}, "e": set()}
ORDER = ["a", "b", "c", "d", "e"]
TRUE = shutil.which("true") or "true"  # stands in for dvc: `dvc commit` accepts anything and succeeds


def test_closure_and_needs_follow_the_dag() -> None:
    within = set(GRAPH)
    assert scheduler.downstream_closure({"b"}, GRAPH, within) == {"b", "d"}
    assert scheduler.downstream_closure({"a"}, GRAPH, within) == {"a", "b", "c", "d"}
    assert scheduler.downstream_closure(set(), GRAPH, within) == set()
    assert scheduler.needed(["d"], GRAPH) == {"a", "b", "c", "d"}
    assert scheduler.downstream_closure({"a"}, GRAPH, {"a", "c"}) == {"a", "c"}  # never beyond the targets


def test_the_head_of_the_longest_chain_goes_first() -> None:
    # e and a are both ready at once: a heads the chain a -> b -> d, e nothing; b and c tie (registry order)
    assert scheduler.critical_order(ORDER, GRAPH) == ["a", "b", "c", "d", "e"]
    graph = {"lone": set(), "x": set(), "y": {"x"}, "z": {"y"}}
    assert scheduler.critical_order(["lone", "x", "y", "z"], graph) == ["x", "y", "lone", "z"]
    order = scheduler.critical_order(stage_names(), scheduler.upstream(stage_names()))
    assert order.index("diagnose") > order.index("train@ncf")  # only the report waits on it: it fills the tail
    assert order.index("train@sim-only") < order.index("train@real-only")  # aligned waits on it


def test_registry_graph_aligned_waits_for_sim_only() -> None:
    graph = scheduler.upstream(stage_names())
    assert "train@sim-only" in graph["train@aligned"]
    assert graph["tools"] == set() and graph["measure"] == set()
    assert {f"train@{v}" for v in ("aligned", "ncf")} <= graph["evaluate"]


def _runner(log: Path, fail: str | None = None, seconds: float | dict[str, float] = 0.3) -> scheduler.Runner:
    """Each stage appends its start and end time and the cores it was given to `log`; `fail` exits 3."""

    def run(name: str, workers: int) -> subprocess.Popen[str]:
        wait = seconds[name] if isinstance(seconds, dict) else seconds
        code = (
            f"import json, time, sys; t = time.time(); time.sleep({wait}); "
            f"open({str(log)!r}, 'a').write(json.dumps([{name!r}, t, time.time(), {workers}]) + '\\n'); "
            f"print('out of {name}'); sys.exit({3 if name == fail else 0})"
        )
        return subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )

    return run


def _spans(log: Path) -> dict[str, tuple[float, float]]:
    return {n: (t0, t1) for n, t0, t1, _ in map(json.loads, log.read_text().splitlines())}


def test_stages_started_together_share_the_cores_and_a_lone_stage_gets_them_all(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(scheduler, "usable_cores", lambda: 4)
    graph = {"long": set(), "short": set(), "after": {"short"}, "last": {"long", "after"}}
    log = tmp_path / "log"
    runner = _runner(log, seconds={"long": 1.5, "short": 0.2, "after": 0.2, "last": 0.0})
    assert scheduler.run_parallel(set(graph), graph, list(graph), 2, runner, TRUE, {}, lambda _: None) == 0
    workers = {n: w for n, _, _, w in map(json.loads, log.read_text().splitlines())}
    # two at once: half each; `after` beside the one still running: the cores it leaves; `last` alone: all
    assert workers == {"long": 2, "short": 2, "after": 2, "last": 4}


def test_two_at_a_time_in_dependency_order(tmp_path: Path) -> None:
    log, lines = tmp_path / "log", []
    code = scheduler.run_parallel(set(GRAPH), GRAPH, ORDER, 2, _runner(log, seconds=1.0), TRUE, {}, lines.append)
    assert code == 0
    spans = _spans(log)
    assert set(spans) == set(GRAPH)
    for name, ups in GRAPH.items():
        assert all(spans[u][1] <= spans[name][0] for u in ups), name  # starts after what it reads ended
    events = sorted([(t0, 1) for t0, _ in spans.values()] + [(t1, -1) for _, t1 in spans.values()])
    running = peak = 0
    for _, step in events:
        running += step
        peak = max(peak, running)
    assert peak == 2  # side by side, never more than --jobs
    assert any(line.startswith("Running stage 'd':") for line in lines) and "out of d" in lines
    assert any(line.startswith("done 'd' in ") for line in lines)


def test_a_failure_stops_what_reads_it_and_returns_its_code(tmp_path: Path) -> None:
    log, lines = tmp_path / "log", []
    code = scheduler.run_parallel(set(GRAPH), GRAPH, ORDER, 1, _runner(log, fail="b"), TRUE, {}, lines.append)
    assert code == 3
    ran = set(_spans(log))
    assert "b" in ran and "d" not in ran  # d reads b: never started
    assert any("stage 'b' failed (exit 3)" in line for line in lines)


def test_a_failed_commit_is_an_error(tmp_path: Path) -> None:
    false = shutil.which("false") or "false"
    with pytest.raises(scheduler.UserError, match="dvc commit"):
        scheduler.run_parallel({"a"}, GRAPH, ORDER, 2, _runner(tmp_path / "log", seconds=0.0), false, {}, print)


def test_a_failed_commit_says_why_though_dvc_was_quiet(tmp_path: Path) -> None:
    """DVC's --quiet keeps its error to itself: the commit is asked again without it, for the reason."""
    dvc = tmp_path / "dvc"
    script = 'case " $* " in *" --quiet "*) exit 1;; esac\necho "ERROR: failed to commit a - no policy" >&2\nexit 1\n'
    dvc.write_text("#!/bin/sh\n" + script)
    dvc.chmod(0o755)
    with pytest.raises(scheduler.UserError, match="dvc commit a: ERROR: failed to commit a - no policy"):
        scheduler.run_parallel({"a"}, GRAPH, ORDER, 2, _runner(tmp_path / "log", seconds=0.0), str(dvc), {}, print)


def test_unknown_target_names_the_known_ones() -> None:
    with pytest.raises(scheduler.UserError, match="--stage: expected one of tools"):
        scheduler.check_targets(["tools", "nope"])
