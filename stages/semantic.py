"""Stage `semantic`: the part-segmentation network trained on the sim tools' part labels, its part probabilities
for every sim and every measured tool, its weights (for stage crayon-side), and its mIoU on held-out sim tools and
on the measured tools (against the world's oracle; unavailable for an imported recording). docs/semantic.md."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from learning.semantic import (
    MIN_POINTS,
    SegConfig,
    ToolClouds,
    iou_summary,
    part_iou,
    predict_parts,
    train_segmentation,
)
from learning.semantic_data import BUILT_IN, FeatureSource, GivenFeatures, ScanAugment
from learning.splits import held_out_groups
from learning.train import save_checkpoint, torch_threads
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.store import Artifact
from schemas.base import config_from
from schemas.params import SemanticParams
from schemas.params.semantic import FeaturesParams

#: the stage's random streams (ctx.rng(name, i)): the held-out tools, the training draws
RNG_STREAMS = {"split": 0, "train": 1}
WHERE = "semantic.features.path"


def category_mask(category_names: list[str], part_names: list[str], category_parts: dict[str, list[str]]) -> np.ndarray:
    """(n_categories, K) bool: the parts each category has (tools.zarr attrs category_parts)."""
    return np.array([[p in category_parts[c] for p in part_names] for c in category_names])


def _read_feature_file(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        raise UserError(f"{WHERE}: expected an .npz file or a zarr group, found no file at {path}")
    try:
        if path.suffix == ".npz":
            with np.load(path) as f:
                return {k: f[k] for k in f.files}
        import zarr

        g = zarr.open_group(str(path), mode="r")
        return {k: g[k][...] for k in g.array_keys()}
    except Exception as exc:  # noqa: BLE001  any unreadable file is the user's to fix: say which and why
        raise UserError(f"{WHERE}: expected an .npz file or a zarr group, found {path} unreadable ({exc})") from None


def load_given_features(path: Path, shapes: dict[str, tuple[int, int]]) -> dict[str, np.ndarray]:
    """The user's per-point features: arrays `sim` (tool, point, C) and `measured` (measured_tool, point, C),
    finite floats of one channel count C, their (tools, points) as `shapes` says. Anything else is one clear
    error (exit 2) naming the array, the expected and the found."""
    arrays = _read_feature_file(path)
    out, channels = {}, None
    for key, (n_tools, n_points) in shapes.items():
        if key not in arrays:
            raise UserError(f"{WHERE}: array {key}: expected it in {path}, found only {sorted(arrays) or 'no arrays'}")
        a = arrays[key]
        c = a.shape[2] if a.ndim == 3 else "C"
        if a.ndim != 3 or a.shape[:2] != (n_tools, n_points) or (channels is not None and a.shape[2] != channels):
            raise UserError(
                f"{WHERE}: array {key}: expected shape ({n_tools}, {n_points}, {channels or c}) "
                f"(tool, point, channel), found {a.shape}"
            )
        if a.shape[2] == 0 or not np.issubdtype(a.dtype, np.number):
            raise UserError(
                f"{WHERE}: array {key}: expected numbers in at least one channel, "
                f"found dtype {a.dtype} with {a.shape[2]} channels"
            )
        if not np.isfinite(a).all():
            raise UserError(
                f"{WHERE}: array {key}: expected finite values, found {int((~np.isfinite(a)).sum())} NaN or inf"
            )
        channels = a.shape[2]
        out[key] = a.astype(np.float32)
    return out


def _clouds(
    tools: Artifact, measured: Artifact, f: FeaturesParams, root: Path
) -> tuple[ToolClouds, ToolClouds, FeatureSource]:
    """The sim and the measured tool clouds, each with the user's features when the source is a file (a relative
    path is under `root`)."""
    if list(measured.attrs["category_names"]) != list(tools.attrs["category_names"]):
        raise UserError(
            f"semantic: measured.attrs.category_names: expected the tools' {tools.attrs['category_names']}, "
            f"found {measured.attrs['category_names']}"
        )
    sim = ToolClouds(
        tools.numpy("points"),
        tools.numpy("normals"),
        tools.numpy("category").astype(np.int64),
        tools.numpy("part").astype(np.int64),
    )
    real = ToolClouds(
        measured.numpy("tool_points"), measured.numpy("tool_normals"), measured.numpy("tool_category").astype(np.int64)
    )
    if real.points.shape[1] < MIN_POINTS:
        raise UserError(
            f"semantic: measured.tool_points: expected at least {MIN_POINTS} points per tool, "
            f"found {real.points.shape[1]}"
        )
    if f.source != "file":
        return sim, real, BUILT_IN[f.source]
    path = Path(f.path) if Path(f.path).is_absolute() else root / f.path
    given = load_given_features(path, {"sim": sim.points.shape[:2], "measured": real.points.shape[:2]})
    sim = ToolClouds(sim.points, sim.normals, sim.category, sim.part, given["sim"])
    real = ToolClouds(real.points, real.normals, real.category, None, given["measured"])
    return sim, real, GivenFeatures(channels=given["sim"].shape[2])


def _measured_truth(oracle: Artifact, real: ToolClouds) -> np.ndarray | None:
    """The measured tools' true parts from the world's oracle; None when the oracle has none (an import)."""
    if not oracle.attrs.get("available"):
        return None
    part = oracle.numpy("tool_part").astype(np.int64)
    if part.shape != real.points.shape[:2]:
        raise UserError(
            f"semantic: oracle.tool_part: expected shape {real.points.shape[:2]} (the measured tools), "
            f"found {part.shape}"
        )
    return part


def run(ctx: StageContext) -> None:
    p = ctx.section_as(SemanticParams)
    tools = ctx.read("tools")
    part_names, category_names = list(tools.attrs["part_names"]), list(tools.attrs["category_names"])
    allowed = category_mask(category_names, part_names, tools.attrs["category_parts"])
    sim, real, source = _clouds(tools, ctx.read("measured"), p.features, ctx.root)
    truth = _measured_truth(ctx.read("oracle"), real)
    held = _held_out(sim, p.held_out, ctx.rng("split"))
    with torch_threads(p.threads):
        model, losses = train_segmentation(
            sim,
            np.flatnonzero(~held),
            allowed,
            source,
            config_from(SegConfig, p),
            config_from(ScanAugment, p),
            ctx.rng("train"),
            ctx.seed,
        )
        save_checkpoint(model, ctx.output_file("semantic_model"))
        sim_prob = predict_parts(model, sim, allowed, source)
        real_prob = predict_parts(model, real, allowed, source)

    w = ctx.writer("semantic_parts")
    w.write("sim_prob", sim_prob)
    w.write("measured_prob", real_prob)
    w.write("held_out", held)
    w.set_attrs(
        part_names=part_names,
        category_names=category_names,
        features={"source": source.name, "channels": source.channels, "path": p.features.path},
    )
    ctx.write_json(
        "semantic_metrics",
        _metrics(sim, sim_prob, held, real, real_prob, truth, allowed, category_names, part_names, losses),
    )


def _held_out(sim: ToolClouds, share: float, rng: np.random.Generator) -> np.ndarray:
    """Which sim tools are held out (`share` of each category, at least one); some must be left to train on."""
    n_tools = len(sim.category)
    held = np.zeros(n_tools, bool)
    held[held_out_groups(np.arange(n_tools), share, rng, strata=sim.category, at_least_one=True)] = True
    if not (~held).any():
        raise UserError(
            f"semantic.held_out: expected a fraction that leaves training tools, found {share} "
            f"holding out all {n_tools}"
        )
    return held


def _metrics(
    sim: ToolClouds,
    sim_prob: np.ndarray,
    held: np.ndarray,
    real: ToolClouds,
    real_prob: np.ndarray,
    truth: np.ndarray | None,
    allowed: np.ndarray,
    category_names: list[str],
    part_names: list[str],
    losses: list[float],
) -> dict[str, Any]:
    """mIoU per part and category on the held-out sim tools and on the measured tools (null where unavailable)."""

    def score(prob: np.ndarray, true: np.ndarray, category: np.ndarray) -> dict[str, Any]:
        return iou_summary(part_iou(prob.argmax(-1), true, category, allowed), category_names, part_names, allowed)

    assert sim.part is not None
    held_score = score(sim_prob[held], sim.part[held], sim.category[held]) if held.any() else {"miou": None}
    real_score = score(real_prob, truth, real.category) if truth is not None else {"miou": None}
    return {
        "sim_held_out": {"tools": int(held.sum()), **held_score},
        "measured": {"tools": len(real.category), "available": truth is not None, **real_score},
        "final_loss": round(float(np.mean(losses[-10:])), 6),
    }
