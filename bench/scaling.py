"""Scaling: wall time and peak memory of the data stages at 1x, 2x, 4x the default episodes; the dask speedup
of `simulate` on a distributed.LocalCluster of 1 and 2 workers; projections to the paper's scale.

Each stage runs as `scf run stage NAME` in a fresh subprocess, in a scratch project root (bench/out/scaling/),
so its peak RSS (os.wait4's ru_maxrss of that process) holds the imports, the inputs it reads and whatever it
keeps of the outputs. The scaling runs use SCF_DASK_ADDRESS=sync: everything in that one process, so the time
is one core's time (the per-core throughput of the projections) and the memory is the whole stage's. Scaling
is by episodes.per_tool (sim side; tools.zarr stays the same) and by the world's per_height (real side).

Not part of the default `python -m bench` (it takes minutes): run it as `python -m bench scaling`.
Knobs (env): SCF_BENCH_SCALES (default "1,2,4"), SCF_BENCH_REPEATS (default 2; every figure is measured that
many times and all samples go to the JSON), SCF_BENCH_CLUSTER_SCALE (default the largest scale),
SCF_BENCH_PARTS (default "scaling,cluster"; "cluster" alone reruns only the LocalCluster comparison),
SCF_BENCH_WAIT_IDLE (seconds, default 0: before each cluster run, wait up to this long for both cores to be idle;
a speedup measured while another job holds a core says nothing about the code, so each run records the idle
cores it started with).
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench._common import row

REPO = Path(__file__).resolve().parent.parent
SCRATCH = REPO / "bench" / "out" / "scaling"
SCF = [sys.executable, "-m", "commands.cli"]
DATA_STAGES = ("simulate", "tactile", "label-prob", "label-force", "label-real")
SETUP = {"simulate": ("tools",), "label-real": ("measure", "calibrate")}  # run (untimed) before the first scale run
STAGE_MODULE = {s: "stages." + s.replace("-", "_") for s in DATA_STAGES}
OUTPUT = {
    "simulate": "sim/dynamics.zarr",
    "tactile": "sim/tactile.zarr",
    "label-prob": "sim/label_prob.zarr",
    "label-force": "sim/label_force.zarr",
    "label-real": "real/labels.zarr",
}
MEM_TARGET = 1.25  # peak RSS at 4x / at 1x (the target set for it)
SPEEDUP_TARGET = 1.7  # 2 vs 1 LocalCluster workers on simulate
PAPER_TOOLS, PAPER_PER_TOOL = 300, 9  # params/paper.yaml
CORES_BIG = 16


# ---------------------------------------------------------------------------------------------- processes
def _wait_rusage(cmd: list[str], cwd: Path, env: dict[str, str], log: Path) -> tuple[float, float, float, int]:
    """(wall s, CPU s, peak RSS MiB, return code) of one fresh process; ru_maxrss of exactly that child (and its
    own waited-for children), which RUSAGE_CHILDREN cannot give once several children have run."""
    with open(log, "ab") as fh:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=fh, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)  # already reaped: keep Popen from waiting again
    cpu = usage.ru_utime + usage.ru_stime
    return wall, cpu, usage.ru_maxrss / 1024.0, proc.returncode  # ru_maxrss is KiB on Linux


def _env(address: str) -> dict[str, str]:
    env = dict(os.environ)
    env["SCF_DASK_ADDRESS"] = address
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _stage(root: Path, name: str, address: str = "sync") -> tuple[float, float, float]:
    wall, cpu, rss, rc = _wait_rusage(
        [*SCF, "run", "stage", name, "--params", "params.yaml"], root, _env(address), root / "bench.log"
    )
    if rc != 0:
        tail = (root / "bench.log").read_text()[-3000:]
        raise RuntimeError(f"scf run stage {name} in {root} failed (exit {rc}):\n{tail}")
    return wall, cpu, rss


def _import_baseline(stage: str) -> float:
    """Peak RSS (MiB) of a process that only imports the stage (python, numpy, zarr, dask, the physics)."""
    code = f"import importlib, pipeline.context; importlib.import_module({STAGE_MODULE[stage]!r})"
    _, _, rss, rc = _wait_rusage([sys.executable, "-c", code], REPO, _env("sync"), SCRATCH / "imports.log")
    return rss if rc == 0 else float("nan")


# ---------------------------------------------------------------------------------------------- scratch roots
def _world_yaml(scale: int) -> str:
    from ruamel.yaml import YAML

    doc = YAML(typ="safe").load((REPO / "worlds" / "default.yaml").read_text())
    for ep in doc["episodes"].values():
        ep["per_height"] = int(ep.get("per_height", 1)) * scale  # more measured episodes, same tools
    doc["name"] = f"default-x{scale}"
    import io

    buf = io.StringIO()
    YAML(typ="safe").dump(doc, buf)
    return buf.getvalue()


def _make_root(scale: int) -> Path:
    from ruamel.yaml import YAML

    from schemas.params import Params

    root = SCRATCH / f"x{scale}"
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    world = root / f"world-x{scale}.yaml"
    world.write_text(_world_yaml(scale))
    doc = Params().model_dump(mode="json")  # the defaults (= params.yaml), scaled
    doc["episodes"]["per_tool"] *= scale
    doc["measure"]["world"] = str(world)
    with open(root / "params.yaml", "w") as fh:
        YAML(typ="safe").dump(doc, fh)
    return root


def _frames(root: Path, stage: str) -> int:
    import zarr

    g = zarr.open_group(str(root / "artifacts" / OUTPUT[stage]), mode="r")
    first = "t" if stage == "simulate" else min(g.array_keys())
    return int(g[first].shape[0])


def _hash(root: Path, rel: str) -> str:
    from pipeline.store import content_hash

    return content_hash(root / "artifacts" / rel)


# ---------------------------------------------------------------------------------------------- cluster
def _idle_cores(seconds: float = 1.0) -> float:
    """Cores left idle by every process on the machine over `seconds` (from /proc/stat)."""

    def sample() -> tuple[int, int]:
        with open("/proc/stat") as fh:
            v = [int(x) for x in fh.readline().split()[1:]]
        return v[3] + v[4], sum(v[:8])  # idle + iowait, total

    (i0, t0), _ = sample(), time.sleep(seconds)
    i1, t1 = sample()
    return (os.cpu_count() or 1) * (i1 - i0) / max(t1 - t0, 1)


def _wait_idle(limit_s: float, need: float = 1.8) -> float:
    deadline, idle = time.monotonic() + limit_s, _idle_cores()
    while idle < need and time.monotonic() < deadline:
        idle = _idle_cores(2.0)
    return idle


def _cluster_runs(src: Path, repeats: int) -> dict[str, Any]:
    """simulate at the cluster scale on LocalClusters of 1 and 2 single-threaded worker processes."""
    from distributed import Client, LocalCluster

    wait = float(os.environ.get("SCF_BENCH_WAIT_IDLE", "0"))
    out: dict[str, Any] = {"wall_s": {}, "peak_rss_mib": {}, "hash": {}, "idle_cores_at_start": {}}
    for n in (1, 2):
        root = SCRATCH / f"cluster-{n}"
        shutil.rmtree(root, ignore_errors=True)
        root.mkdir(parents=True)
        shutil.copy(src / "params.yaml", root / "params.yaml")
        shutil.copytree(src / "artifacts" / "tools.zarr", root / "artifacts" / "tools.zarr")
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:  # warm workers: a long-lived cluster has its imports done
                client.run(_warm)
            walls, rss, idle = [], [], []
            for _ in range(repeats):
                idle.append(_wait_idle(wait))
                w, _, r = _stage(root, "simulate", cluster.scheduler_address)  # CPU s: the workers' is not ours
                walls.append(w)
                rss.append(r)
                print(f"  [cluster] {n} worker(s) {w:7.2f} s wall (idle cores at start {idle[-1]:.1f})", flush=True)
        out["idle_cores_at_start"][n] = idle
        out["wall_s"][n] = walls
        out["peak_rss_mib"][n] = rss
        out["hash"][n] = _hash(root, OUTPUT["simulate"])
    return out


def _warm() -> None:
    import importlib

    importlib.import_module("stages.common")


# ---------------------------------------------------------------------------------------------- run
def run() -> dict[str, Any]:
    scales = tuple(int(s) for s in os.environ.get("SCF_BENCH_SCALES", "1,2,4").split(","))
    repeats = int(os.environ.get("SCF_BENCH_REPEATS", "2"))
    cluster_scale = int(os.environ.get("SCF_BENCH_CLUSTER_SCALE", str(max(scales))))
    parts = os.environ.get("SCF_BENCH_PARTS", "scaling,cluster").split(",")
    SCRATCH.mkdir(parents=True, exist_ok=True)
    if "scaling" not in parts:
        return _cluster_only(cluster_scale, repeats)
    roots = {s: _make_root(s) for s in scales}
    wall: dict[str, dict[int, list[float]]] = {st: {s: [] for s in scales} for st in DATA_STAGES}
    cpu: dict[str, dict[int, list[float]]] = {st: {s: [] for s in scales} for st in DATA_STAGES}
    rss: dict[str, dict[int, list[float]]] = {st: {s: [] for s in scales} for st in DATA_STAGES}
    for rep in range(repeats):
        for s in scales:  # scales interleaved within a repeat: load from other jobs spreads over all of them
            for st in DATA_STAGES:
                if rep == 0:
                    for pre in SETUP.get(st, ()):
                        _stage(roots[s], pre)
                w, c, r = _stage(roots[s], st)
                wall[st][s].append(w)
                cpu[st][s].append(c)
                rss[st][s].append(r)
                print(
                    f"  [scaling] rep {rep + 1}/{repeats} x{s} {st:<12} {w:7.2f} s wall {c:7.2f} s CPU {r:8.1f} MiB",
                    flush=True,
                )
    frames = {st: {s: _frames(roots[s], st) for s in scales} for st in DATA_STAGES}
    episodes = {s: _episodes(roots[s]) for s in scales}
    base = {st: [_import_baseline(st) for _ in range(repeats)] for st in DATA_STAGES}
    cluster = _cluster_runs(roots[cluster_scale], repeats)
    cluster["scale"] = cluster_scale
    cluster["sync_wall_s"] = wall["simulate"][cluster_scale]
    cluster["sync_hash"] = _hash(roots[cluster_scale], OUTPUT["simulate"])
    cluster["identical"] = len({cluster["hash"][1], cluster["hash"][2], cluster["sync_hash"]}) == 1

    lo, hi = min(scales), max(scales)
    med = statistics.median
    rows, per_stage = [], {}
    for st in DATA_STAGES:
        t_lo, t_hi = min(wall[st][lo]), min(wall[st][hi])  # min of repeats: the least disturbed run
        c_lo, c_hi = min(cpu[st][lo]), min(cpu[st][hi])
        f_lo, f_hi = frames[st][lo], frames[st][hi]
        marginal = (c_hi - c_lo) / max(f_hi - f_lo, 1)  # CPU s per extra frame: startup and imports cancel
        per_stage[st] = {
            "frames": frames[st],
            "wall_s": wall[st],
            "cpu_s": cpu[st],
            "peak_rss_mib": rss[st],
            "import_rss_mib": base[st],
            "marginal_cpu_s_per_frame": marginal,
            "marginal_wall_s_per_frame": (t_hi - t_lo) / max(f_hi - f_lo, 1),
            "fixed_s": t_lo - marginal * f_lo,
            "frames_per_s_per_core": 1.0 / marginal if marginal > 0 else None,
        }
        rows.append(
            row(
                f"scaling.mem[{st}] x{hi}/x{lo}",
                "MiB",
                med(rss[st][hi]),
                med(rss[st][lo]),
                higher_is_better=False,
                target=MEM_TARGET,
            )
        )
        rows.append(
            row(
                f"scaling.time[{st}] x{hi}/(x{lo}*{hi // lo})",
                "s",
                t_hi,
                t_lo * hi / lo,
                higher_is_better=False,
                target=1.0,
            )
        )
    rows += _cluster_rows(cluster)
    w1, w2 = min(cluster["wall_s"][1]), min(cluster["wall_s"][2])
    projection = _project(per_stage, episodes, frames, scales, w1 / w2)
    _print_tables(per_stage, scales, cluster, projection)
    return {
        "rows": rows,
        "scales": scales,
        "repeats": repeats,
        "episodes": episodes,
        "stages": per_stage,
        "cluster": cluster,
        "projection": projection,
        "config": {
            "scheduler": "sync (one process, one core)",
            "scaled": "episodes.per_tool and world per_height",
            "memory": "os.wait4 ru_maxrss of the stage process",
        },
    }


def _cluster_rows(cluster: dict[str, Any]) -> list[dict[str, Any]]:
    w1, w2 = min(cluster["wall_s"][1]), min(cluster["wall_s"][2])
    return [
        row(
            f"scaling.simulate LocalCluster 2w vs 1w (x{cluster['scale']})",
            "speedup",
            w1 / w2,
            1.0,
            target=SPEEDUP_TARGET,
        ),
        row("scaling.simulate 2w == 1w == sync bytes", "bool", float(cluster["identical"]), 1.0, target=1.0),
    ]


def _cluster_only(scale: int, repeats: int) -> dict[str, Any]:
    """Only the LocalCluster comparison, with its own sync reference run (SCF_BENCH_PARTS=cluster)."""
    root = _make_root(scale)
    _stage(root, "tools")
    sync = [_stage(root, "simulate")[0] for _ in range(repeats)]
    cluster = _cluster_runs(root, repeats)
    cluster.update(scale=scale, sync_wall_s=sync, sync_hash=_hash(root, OUTPUT["simulate"]))
    cluster["identical"] = len({cluster["hash"][1], cluster["hash"][2], cluster["sync_hash"]}) == 1
    print(
        f"\nsimulate at x{scale}: sync {'/'.join(f'{x:.1f}' for x in sync)} s, LocalCluster 1 worker "
        f"{'/'.join(f'{x:.1f}' for x in cluster['wall_s'][1])} s, 2 workers "
        f"{'/'.join(f'{x:.1f}' for x in cluster['wall_s'][2])} s; bytes identical: {cluster['identical']}\n",
        flush=True,
    )
    return {"rows": _cluster_rows(cluster), "repeats": repeats, "cluster": cluster}


def _episodes(root: Path) -> dict[str, int]:
    import zarr

    out = {}
    for side, rel in (("sim", "sim/dynamics.zarr"), ("real", "real/measured.zarr")):
        g = zarr.open_group(str(root / "artifacts" / rel), mode="r")
        out[side] = int(g["frame_offsets"].shape[0]) - 1
    return out


def _project(
    per_stage: dict[str, Any],
    episodes: dict[int, dict[str, int]],
    frames: dict[str, dict[int, int]],
    scales: tuple[int, ...],
    speedup2: float,
) -> dict[str, Any]:
    """Paper-scale seconds from the measured CPU s/frame (one core's throughput) plus the fixed start-up:
    on 1 core; on 16 cores ideally; on 16 cores at the parallel efficiency the 2-worker cluster showed."""
    hi = max(scales)
    sim_frames_per_episode = frames["simulate"][hi] / episodes[hi]["sim"]
    paper_sim_frames = PAPER_TOOLS * PAPER_PER_TOOL * sim_frames_per_episode
    efficiency = min(1.0, speedup2 / 2.0)
    out: dict[str, Any] = {
        "paper_sim_frames": paper_sim_frames,
        "paper_real_frames": frames["label-real"][min(scales)] // min(scales),
        "parallel_efficiency_2w": efficiency,
        "cores": CORES_BIG,
        "stages": {},
    }
    for st, d in per_stage.items():
        n = out["paper_real_frames"] if st == "label-real" else paper_sim_frames  # paper.yaml keeps the default world
        work, fixed = d["marginal_cpu_s_per_frame"] * n, max(d["fixed_s"], 0.0)
        out["stages"][st] = {
            "frames": n,
            "one_core_s": work + fixed,
            "many_cores_ideal_s": work / CORES_BIG + fixed,
            "many_cores_at_2w_efficiency_s": work / (CORES_BIG * efficiency) + fixed,
        }
    return out


def _print_tables(
    per_stage: dict[str, Any], scales: tuple[int, ...], cluster: dict[str, Any], projection: dict[str, Any]
) -> None:
    def samples(v: list[float], f: str) -> str:
        return "/".join(format(x, f) for x in v)

    print("\nscaling: wall s, CPU s and peak RSS MiB per run (SCF_DASK_ADDRESS=sync, every repeat shown)")
    head = f"{'stage':<12} {'imports MiB':>12} " + " ".join(
        f"{'x' + str(s) + ' frames':>10} {'wall s':>11} {'CPU s':>11} {'peak MiB':>11}" for s in scales
    )
    print(head)
    for st, d in per_stage.items():
        cells = " ".join(
            f"{d['frames'][s]:>10} {samples(d['wall_s'][s], '.1f'):>11} {samples(d['cpu_s'][s], '.1f'):>11} "
            f"{samples(d['peak_rss_mib'][s], '.0f'):>11}"
            for s in scales
        )
        print(f"{st:<12} {samples(d['import_rss_mib'], '.0f'):>12} {cells}")
    print(
        f"\nsimulate on a LocalCluster (x{cluster['scale']}): sync {samples(cluster['sync_wall_s'], '.1f')} s, "
        f"1 worker {samples(cluster['wall_s'][1], '.1f')} s, 2 workers {samples(cluster['wall_s'][2], '.1f')} s "
        f"(idle cores at start {samples(cluster['idle_cores_at_start'][2], '.1f')}); "
        f"bytes identical to sync: {cluster['identical']}"
    )
    print(
        f"\nprojection to params/paper.yaml ({projection['paper_sim_frames']:,.0f} sim frames, "
        f"{projection['paper_real_frames']:,} real frames: the default world; minutes; "
        f"2-worker efficiency {projection['parallel_efficiency_2w']:.2f})"
    )
    print(
        f"{'stage':<12} {'frames/s/core':>14} {'1 core':>8} {f'{CORES_BIG} cores ideal':>16} "
        f"{f'{CORES_BIG} cores at 2w eff.':>20}"
    )
    for st, p in projection["stages"].items():
        fps = per_stage[st]["frames_per_s_per_core"]
        print(
            f"{st:<12} {fps or float('nan'):>14,.0f} {p['one_core_s'] / 60:>8.1f} "
            f"{p['many_cores_ideal_s'] / 60:>16.1f} "
            f"{p['many_cores_at_2w_efficiency_s'] / 60:>20.1f}"
        )
    print(flush=True)
