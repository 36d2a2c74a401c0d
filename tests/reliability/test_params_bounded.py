"""Params loading is bounded (size, encoding, depth, aliases) and strict; `scf params check` refuses what a
stage would refuse."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from commands.cli import app
from pipeline.params import MAX_NODES

runner = CliRunner()


def _check(path: Path) -> tuple[int, str]:
    res = runner.invoke(app, ["params", "check", str(path)])
    return res.exit_code, res.output


def _bomb(levels: int = 9) -> str:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"a{i}: &a{i} [{', '.join(f'*a{i - 1}' for _ in range(9))}]" for i in range(1, levels)]
    return "\n".join(lines) + f"\ntools: {{per_category: *a{levels - 1}}}\n"


CASES = {
    "binary": (bytes(range(256)) * 8, "expected UTF-8 YAML text"),
    "NUL bytes": (b"seed: 1\n\0\0\0", "found a NUL byte"),
    "too large": (b"# " + b"x" * (2 * 2**20) + b"\n", "expected a params file of at most 1 MiB"),
    "deeply nested flow": (b"tools: " + b"[" * 5000 + b"]" * 5000 + b"\n", "nesting"),
    "nested past the limit": (
        ("x: " + "{a: " * 40 + "1" + "}" * 40 + "\n").encode(),
        "expected nesting at most 32 deep",
    ),
    "block style nested past the limit": (
        "".join(f"{' ' * i}k{i}:\n" for i in range(40)).encode() + b" " * 40 + b"1\n",
        "expected nesting at most 32 deep",
    ),
    "alias bomb": (_bomb().encode(), f"expected at most {MAX_NODES} values (aliases expanded)"),
    "not a mapping": (b"- 1\n- 2\n", "expected a mapping of params sections, found list"),
    "invalid YAML": (b"seed: [1, 2\n", "not valid YAML"),
    "a date": (b"seed: 2026-12-17\n", "expected numbers, strings, booleans, lists and mappings only"),
    "true for an int": (b"seed: true\n", "seed: Input should be a valid integer"),
    "string for an int": (b"tools: {per_category: '4'}\n", "tools.per_category: Input should be a valid integer"),
    "float for an int": (b"tools: {per_category: 4.5}\n", "tools.per_category: Input should be a valid integer"),
    "int for a bool": (b"calibrate: {force_only: 1}\n", "calibrate.force_only: Input should be a valid boolean"),
    "unknown effect": (b"sensor: {effects: [{name: no-such-effect}]}\n", "no-such-effect"),
    "NaN effect param": (b"sensor: {effects: [{name: viscoelastic, params: {tau_r: .nan}}]}\n", "params.tau_r"),
    "huge effect param": (b"sensor: {effects: [{name: viscoelastic, params: {tau_r: 1e300}}]}\n", "params.tau_r"),
    "missing plugin": (b"sensor: {plugins: [no_such_plugin_module_xyz]}\n", "no_such_plugin_module_xyz"),
    "an ensemble without the folded threshold": (
        b"train: {members: 3, fold_threshold: false}\n",
        "train: members: expected 1 unless train.fold_threshold is true",
    ),
    "unknown world": (b"measure: {world: atlantis}\n", "measure.world: expected a world name"),
    "import path missing": (
        b"measure: {source: import, path: /no/such/recording}\n",
        "measure.path: expected a recording directory",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_params_files_get_one_bounded_error(case: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    data, expected = CASES[case]
    path = tmp_path / "params.yaml"
    path.write_bytes(data)
    monkeypatch.chdir(Path(__file__).resolve().parents[2])  # worlds/ is found from the repository root
    t0 = time.perf_counter()
    code, out = _check(path)
    assert time.perf_counter() - t0 < 20, "a params check must not take minutes"
    assert code == 2, out
    assert expected in out, out
    assert "Traceback" not in out and len(out) < 5000, out[:2000]


def test_the_committed_params_files_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    repo = Path(__file__).resolve().parents[2]
    monkeypatch.chdir(repo)
    for name in ("params.yaml", "params/paper.yaml", "params/bench.yaml", "params/dev.yaml", "params/policy.yaml"):
        code, out = _check(repo / name)
        assert code == 0 and "valid" in out, out


def test_a_stage_refuses_the_same_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "params.yaml").write_text("seed: true\n")
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["run", "stage", "tools"])
    assert res.exit_code == 2 and "seed: Input should be a valid integer" in res.output
    assert not (tmp_path / "artifacts" / "tools.zarr").exists()


def test_the_development_copy_is_the_benchmark_at_another_world_seed() -> None:
    """Choices made on params/dev.yaml hold for params/bench.yaml only if nothing else differs."""
    from pipeline.params import load_params

    repo = Path(__file__).resolve().parents[2]
    bench = load_params(repo / "params/bench.yaml").model_dump(mode="json")
    dev = load_params(repo / "params/dev.yaml").model_dump(mode="json")
    assert dev["measure"].pop("world_seed") not in (None, bench["measure"].pop("world_seed"))
    assert dev == bench
