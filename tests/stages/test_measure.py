"""measure: worlds, import validation (fuzzed), and the export → import round trip."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import zarr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from commands.cli import app
from pipeline.context import run_stage
from pipeline.store import open_artifact
from schemas.measurement import CALIBRATION, MEASURED
from schemas.oracle import ORACLE
from stages.recording import export_recording
from stages.worlds import load_world, measure_world
from tests.conftest import REPO, write_params

runner = CliRunner()


@pytest.fixture(scope="session")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny world exported in the import format (built once)."""
    os.environ["SCF_DASK_ADDRESS"] = "sync"
    world = load_world("tiny", REPO)
    from schemas.params import Params

    p = Params()
    rec = measure_world(world, p.label_prob, p.label_force)
    out = tmp_path_factory.mktemp("export") / "rec"
    export_recording(rec, out)
    return out


def _arrays_and_attrs(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    g = zarr.open_group(str(path), mode="r")
    attrs = {k: v for k, v in g.attrs.items() if k != "scf"}
    return {k: g[k][...] for k in sorted(g.array_keys())}, attrs


def test_world_writes_measured_calibration_and_oracle(workdir: Path) -> None:
    run_stage("measure")
    measured = open_artifact(workdir / "artifacts/real/measured.zarr", MEASURED)
    oracle = open_artifact(workdir / "artifacts/real/oracle.zarr", ORACLE)
    open_artifact(workdir / "artifacts/real/calibration.zarr", CALIBRATION)
    assert oracle.attrs["available"] is True
    assert oracle.numpy("prob").shape[0] == measured.numpy("t").shape[0]
    assert np.all(np.diff(measured.numpy("t")) > 0)
    assert measured.attrs["rig"]["world"] == "tiny"
    assert oracle.numpy("prob").max() > 0.5  # the scraper does touch the table


def test_a_world_seed_draws_the_same_world_anew(workdir: Path) -> None:
    """measure.world_seed: a development copy of a world (other tools, episodes, noise), reproducible by its seed."""
    run_stage("measure")
    first = _arrays_and_attrs(workdir / "artifacts/real/measured.zarr")[0]["markers"]
    write_params(workdir / "params.yaml", {"measure": {"world": str(REPO / "worlds" / "tiny.yaml"), "world_seed": 123}})
    run_stage("measure")
    dev = _arrays_and_attrs(workdir / "artifacts/real/measured.zarr")[0]["markers"]
    run_stage("measure")
    again = _arrays_and_attrs(workdir / "artifacts/real/measured.zarr")[0]["markers"]
    assert dev.shape != first.shape or not np.array_equal(dev, first)
    np.testing.assert_array_equal(dev, again)


def test_export_then_import_equals_world(workdir: Path, tmp_path: Path) -> None:
    run_stage("measure")
    world_arrays = {n: _arrays_and_attrs(workdir / f"artifacts/real/{n}.zarr") for n in ("measured", "calibration")}
    res = runner.invoke(
        app, ["world", "export", "--config", str(REPO / "worlds/tiny.yaml"), "--out", str(tmp_path / "rec")]
    )
    assert res.exit_code == 0, res.output
    write_params(workdir / "params.yaml", {"measure": {"source": "import", "path": str(tmp_path / "rec")}})
    run_stage("measure")
    for name, (arrays, attrs) in world_arrays.items():
        got_arrays, got_attrs = _arrays_and_attrs(workdir / f"artifacts/real/{name}.zarr")
        assert got_attrs == attrs
        assert sorted(got_arrays) == sorted(arrays)
        for k in arrays:
            assert got_arrays[k].dtype == arrays[k].dtype and np.array_equal(got_arrays[k], arrays[k]), k
    oracle = open_artifact(workdir / "artifacts/real/oracle.zarr", ORACLE)
    assert oracle.attrs["available"] is False and oracle.numpy("prob").shape[0] == 0


# ---------------------------------------------------------------------------------------- fuzzing
def _replace(group_path: Path, name: str, values: np.ndarray, dims: tuple[str, ...] | None = None) -> None:
    g = zarr.open_group(str(group_path), mode="a")
    old = g[name]
    dims = dims if dims is not None else tuple(old.metadata.dimension_names or ())
    attrs = dict(old.attrs)
    del g[name]
    if len(dims) != values.ndim:
        dims = tuple(f"d{i}" for i in range(values.ndim))
    a = g.create_array(
        name,
        shape=values.shape,
        dtype=values.dtype,
        dimension_names=dims,
        attributes=attrs,
        config={"write_empty_chunks": True},
    )  # every chunk, as the format asks
    if values.size:
        a[...] = values


def _get(group_path: Path, name: str) -> np.ndarray:
    return zarr.open_group(str(group_path), mode="r")[name][...]


Mutation = Callable[[Path], None]


def _m(group: str, fn: Callable[[Path], None]) -> Mutation:
    return lambda rec: fn(rec / f"{group}.zarr")


def _set(name: str, fn: Callable[[np.ndarray], np.ndarray], group: str = "measured") -> Mutation:
    return _m(group, lambda g: _replace(g, name, fn(_get(g, name))))


def _poke(value: float, index: int = 3) -> Callable[[np.ndarray], np.ndarray]:
    def f(a: np.ndarray) -> np.ndarray:
        a = a.copy()
        a.reshape(-1)[index % a.size] = value
        return a

    return f


def _drop(name: str, group: str = "measured") -> Mutation:
    return _m(group, lambda g: zarr.open_group(str(g), mode="a").__delitem__(name))


def _extra(group: str = "measured") -> Mutation:
    return _m(group, lambda g: zarr.open_group(str(g), mode="a").create_array("surprise", shape=(3,), dtype="f8"))


def _symlink_out(rec: Path) -> None:
    outside = rec.parent / "outside.bin"
    outside.write_bytes(b"x")
    os.symlink(outside, rec / "measured.zarr" / "sneaky")


def _swap_t(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a[5], a[6] = a[6], a[5]
    return a


def _denorm_quat(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a[2, 3:] *= 1.5
    return a


MUTATIONS: dict[str, tuple[Mutation, str]] = {
    "markers wrong marker count": (
        _set("markers", lambda a: a[:, :, :60]),
        "measured.markers: dim 'marker' expected size 63",
    ),
    "markers wrong ndim": (_set("markers", lambda a: a[..., 0]), "markers: expected 4 dims"),
    "markers float64": (
        _set("markers", lambda a: a.astype(np.float64)),
        "markers: expected dtype float32, found float64",
    ),
    "markers NaN": (_set("markers", _poke(np.nan)), "markers: expected finite values, found nan"),
    "markers inf": (_set("markers", _poke(np.inf)), "markers: expected finite values, found inf"),
    "markers out of range": (_set("markers", _poke(0.5)), "markers: expected values within [-0.05, 0.05]"),
    "t NaN": (_set("t", _poke(np.nan)), "measured.t: expected finite values"),
    "t not increasing": (_set("t", _swap_t), "measured.t: expected strictly increasing times"),
    "t int": (_set("t", lambda a: a.astype(np.int64)), "measured.t: expected dtype float64, found int64"),
    "t too short": (_set("t", lambda a: a[:-1]), "dim 'frame' expected size"),
    "hand quaternion not unit": (_set("hand_pose", _denorm_quat), "measured.hand_pose: expected unit quaternions"),
    "tool quaternion not unit": (_set("tool_pose", _denorm_quat), "measured.tool_pose: expected unit quaternions"),
    "command pose 6 numbers": (_set("command_pose", lambda a: a[:, :6]), "dim 'pose' expected size 7"),
    "tool_pose inf": (_set("tool_pose", _poke(-np.inf, 1)), "tool_pose: expected finite values"),
    "table_z absurd": (_set("table_z", _poke(50.0)), "table_z: expected values within [-1.0, 2.0]"),
    "episode mislabelled": (_set("episode", _poke(7, 0)), "measured.episode: expected episode 0 at frame 0"),
    "tool index out of range": (_set("episode_tool", _poke(9, 0)), "episode_tool: expected tool indices in [0, 1]"),
    "frame offsets decreasing": (
        _set("frame_offsets", lambda a: a[::-1].copy()),
        "frame_offsets: expected non-decreasing offsets",
    ),
    "normals not unit": (_set("tool_normals", lambda a: a * 2), "tool_normals"),
    "tool points wrong xyz": (_set("tool_points", lambda a: a[..., :2]), "dim 'xyz' expected size 3"),
    "grasp gap negative": (_set("grasp_half_gap", _poke(-0.01, 0)), "grasp_half_gap: expected values within"),
    "markers dims renamed": (
        _m("measured", lambda g: _replace(g, "markers", _get(g, "markers"), ("f", "s", "m", "c"))),
        "markers: expected dimension_names",
    ),
    "missing markers": (_drop("markers"), "array 'markers' missing"),
    "missing t": (_drop("t"), "array 't' missing"),
    "missing tool_points": (_drop("tool_points"), "array 'tool_points' missing"),
    "extra array": (_extra(), "unexpected arrays or groups ['surprise']"),
    "calibration missing applied_wrench": (_drop("applied_wrench", "calibration"), "array 'applied_wrench' missing"),
    "calibration NaN load": (_set("load_mass", _poke(np.nan), "calibration"), "load_mass: expected finite values"),
    "calibration one load": (
        _set("load_mass", lambda a: np.zeros_like(a), "calibration"),
        "at least two distinct loads",
    ),
    "calibration extra array": (_extra("calibration"), "unexpected arrays"),
    "calibration wrench 5 dof": (
        _set("applied_wrench", lambda a: a[:, :5], "calibration"),
        "dim 'dof' expected size 6",
    ),
    "symlink out of the directory": (_symlink_out, "symlinks are refused"),
    "no calibration group": (lambda rec: shutil.rmtree(rec / "calibration.zarr"), "not a zarr v3 group"),
}


def _import_fails(workdir: Path, exported: Path, mutate: Mutation, expected: str, tag: str) -> None:
    rec = workdir / f"rec-{tag}"
    shutil.rmtree(rec, ignore_errors=True)
    shutil.copytree(exported, rec)
    (rec / "manifest.json").unlink()  # the rule itself under test, not the manifest that would catch any edit
    mutate(rec)
    write_params(workdir / "params.yaml", {"measure": {"source": "import", "path": str(rec)}})
    before = (
        sorted(p.relative_to(workdir) for p in (workdir / "artifacts").rglob("*") if ".locks" not in p.parts)
        if (workdir / "artifacts").exists()
        else []
    )
    res = runner.invoke(app, ["run", "stage", "measure"])
    assert res.exit_code == 2, res.output
    assert expected in res.output, res.output
    assert "Traceback" not in res.output
    after = (
        sorted(p.relative_to(workdir) for p in (workdir / "artifacts").rglob("*") if ".locks" not in p.parts)
        if (workdir / "artifacts").exists()
        else []
    )
    assert after == before, "a refused import must leave artifacts/ untouched"
    shutil.rmtree(rec)


@pytest.mark.parametrize("case", sorted(MUTATIONS))
def test_malformed_recordings_are_refused(workdir: Path, exported: Path, case: str) -> None:
    mutate, expected = MUTATIONS[case]
    _import_fails(workdir, exported, mutate, expected, "p")


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.sampled_from(
        ["t", "markers", "hand_pose", "tool_pose", "command_pose", "table_z", "tool_points", "tool_normals"]
    ),
    value=st.sampled_from([np.nan, np.inf, -np.inf, 1e6, -1e6]),
    index=st.integers(0, 10_000),
)
def test_fuzzed_corruptions_are_refused(workdir: Path, exported: Path, name: str, value: float, index: int) -> None:
    # every one of these values breaks finiteness, a bound, a unit norm or monotonic time
    _import_fuzz = _set(name, _poke(value, index))
    _import_fails(workdir, exported, _import_fuzz, f"measured.{name}", "h")


def test_dotdot_path_refused(workdir: Path, exported: Path) -> None:
    write_params(workdir / "params.yaml", {"measure": {"source": "import", "path": str(exported) + "/../rec"}})
    res = runner.invoke(app, ["run", "stage", "measure"])
    assert res.exit_code == 2 and "without '..'" in res.output


def test_attrs_the_pipeline_reads_are_required(workdir: Path, exported: Path) -> None:
    def drop_k_t(rec: Path) -> None:
        g = zarr.open_group(str(rec / "calibration.zarr"), mode="a")
        g.attrs["sensor_model"] = {"k_n": 46.0}

    _import_fails(workdir, exported, drop_k_t, "calibration.attrs.sensor_model.k_t: expected a positive number", "a")


def test_rig_errors_change_what_is_observed_never_the_physics() -> None:
    """The tiny world with and without paper-gap's rig errors, same seed, so the same tools and episodes: the
    truth of the motion (the oracle's grasp wrench, the hand's poses) is unchanged, while the tool poses, the
    markers, the points and the calibration are what an imperfect rig records, and the oracle's parts follow
    the scanned points."""
    from physics.rotations import matrix_to_rotvec, quat_to_matrix
    from physics.tools import ToolRequest, generate_tool, part_of_points
    from pipeline.runtime import item_rng
    from schemas.params import Params

    os.environ["SCF_DASK_ADDRESS"] = "sync"
    tiny = load_world("tiny", REPO)
    tiny = tiny.model_copy(update={"observation": tiny.observation.model_copy(update={"tool_point_noise": 0.0})})
    world = tiny.model_copy(update={"rig": load_world("paper-gap", REPO).rig})
    p = Params()
    clean = measure_world(tiny, p.label_prob, p.label_force)
    rec = measure_world(world, p.label_prob, p.label_force)
    np.testing.assert_array_equal(rec.oracle["wrench"], clean.oracle["wrench"])
    np.testing.assert_array_equal(rec.measured["hand_pose"], clean.measured["hand_pose"])
    # the recorded pose is off by a rigid error of the configured size (rotation std 0.009 rad per axis)
    rel = np.einsum(
        "fji,fjk->fik",
        quat_to_matrix(clean.measured["tool_pose"][:, 3:]),
        quat_to_matrix(rec.measured["tool_pose"][:, 3:]),
    )
    assert 1e-3 < np.median(np.linalg.norm(matrix_to_rotvec(rel), axis=1)) < 0.1
    assert not np.allclose(rec.measured["markers"], clean.measured["markers"])
    assert not np.allclose(rec.calibration["markers"], clean.calibration["markers"])
    # one-sided, occluded scans: other points than the generator's, labelled by the part they lie on
    assert not np.allclose(rec.measured["tool_points"], clean.measured["tool_points"], atol=1e-3)
    tp = world.tool_params
    scraper = generate_tool(
        ToolRequest(
            "scraper",
            tp.scraper.model_dump(),
            tp.density.scraper,
            tp.grasp_fraction,
            tp.points,
            tp.dense_samples,
            item_rng(world.seed, "world-tools", 0),
        )
    )
    np.testing.assert_array_equal(clean.measured["tool_points"][0], scraper.points)  # the generator's own tool
    np.testing.assert_array_equal(
        rec.oracle["tool_part"][0], part_of_points(rec.measured["tool_points"][0], scraper.hulls)
    )


def _strings(doc: object) -> list[str]:
    """Every key and string value in a JSON-like document, recursively."""
    if isinstance(doc, dict):
        return [s for k, v in doc.items() for s in (str(k), *_strings(v))]
    if isinstance(doc, (list, tuple)):
        return [s for v in doc for s in _strings(v)]
    return [doc] if isinstance(doc, str) else []


def test_a_world_recording_carries_no_answer(tiny_pipeline: Path) -> None:
    """A synthetic world's recording holds what a real rig's would: its name and kind, never its description,
    its hidden effects, their parameters or its gain error (read from every attribute of both groups)."""
    world = load_world(str(REPO / "worlds" / "tiny.yaml"), REPO)
    texts: list[str] = []
    for name in ("measured.zarr", "calibration.zarr"):
        group = zarr.open_group(str(tiny_pipeline / "artifacts" / "real" / name), mode="r")
        texts += _strings({k: v for k, v in group.attrs.items() if k != "scf"})  # provenance names the world file
        for _, arr in group.arrays():
            texts += _strings(dict(arr.attrs))
    joined = "\n".join(texts).lower()
    assert world.description.lower() not in joined
    for effect in world.hidden_effects:
        assert effect.name.lower() not in joined, f"hidden effect {effect.name} in the recording's attributes"
    assert "hidden" not in joined and "gain_error" not in joined
    rig = zarr.open_group(str(tiny_pipeline / "artifacts" / "real" / "measured.zarr"), mode="r").attrs["rig"]
    assert rig == {"kind": "synthetic world", "world": world.name}
