"""Stage demos on the tiny config: the expert's demonstrations recorded through the tiny world's rig, consistent
row layout, the expert's success as a metric, the same bytes twice."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.context import run_stage
from pipeline.store import open_artifact
from schemas.policy import DEMOS
from tests.conftest import write_params

FAST = {"policy": {"demos": {"seen_tools": 1, "episodes": 2}, "scrape": {"steps": 36}}}


def _root(tiny_tools: Path, at: Path) -> Path:
    shutil.copytree(tiny_tools, at / "artifacts" / "tools.zarr")
    write_params(at / "params.yaml", FAST)
    return at


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(path.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(path)).encode() + p.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def demo_root(tiny_tools: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = _root(tiny_tools, tmp_path_factory.mktemp("demos") / "a")
    run_stage("demos", "params.yaml", root=root)
    return root


def test_demos_record_the_rig_stream_and_the_experts_actions(demo_root: Path) -> None:
    art = open_artifact(demo_root / "artifacts/policy/demos.zarr", DEMOS)
    n = lambda k: art.numpy(k)  # noqa: E731
    assert len(n("tool")) == 2 and art.attrs["world"] == "tiny" and art.attrs["task"] == "scrape"
    assert n("frame_stop")[-1] == len(n("t")) and n("step_stop")[-1] == len(n("action"))
    for e in range(2):
        frames = n("step_frame")[n("step_start")[e]: n("step_stop")[e]]
        assert np.all((frames >= n("frame_start")[e]) & (frames < n("frame_stop")[e]))
        assert np.all(np.diff(frames) == 3)  # 30 Hz frames, 10 Hz commands
    assert set(np.round(n("table_z"), 6)) <= {0.0, 0.02, 0.04}
    assert np.all(n("success")) and art.attrs["expert_success"] == 1.0
    assert np.abs(n("markers")).max() > 0  # the rig saw the gel deform
    m = json.loads((demo_root / "artifacts/policy/demos.json").read_text())
    assert m["scrape"]["sr"] == 1.0 and m["scrape"]["trials"] == 2 and 0 < m["scrape"]["sr_lo"] < 1.0


def test_demos_repeat_their_bytes(demo_root: Path, tiny_tools: Path, tmp_path: Path) -> None:
    again = _root(tiny_tools, tmp_path / "b")
    run_stage("demos", "params.yaml", root=again)
    assert _digest(again / "artifacts/policy/demos.zarr") == _digest(demo_root / "artifacts/policy/demos.zarr")
