"""Synthetic worlds for the stages and the commands: a world file by name or path, validated, and its recording
built by the engine (`scf world export`, `scf params check` and stage measure share these)."""

from __future__ import annotations

import functools
from pathlib import Path

from physics.world import Recording, WorldError, WorldServices, build_world
from pipeline.errors import ParamsError
from pipeline.params import read_yaml, validate_document
from pipeline.runtime import item_rng, map_items
from schemas.params import LabelForceParams, LabelProbParams
from schemas.world import WorldConfig
from stages.common import scene_config, simulate_item


def load_world(name_or_path: str, root: Path) -> WorldConfig:
    """A world by name (worlds/NAME.yaml) or by path, validated; errors name the file and the key."""
    path = Path(name_or_path)
    if path.suffix not in {".yaml", ".yml"}:
        path = root / "worlds" / f"{name_or_path}.yaml"
    elif not path.is_absolute():
        path = root / path
    if not path.is_file():
        known = sorted(p.stem for p in (root / "worlds").glob("*.yaml"))
        raise ParamsError(
            f"measure.world: expected a world name ({', '.join(known)}) or a YAML path, found {name_or_path!r}"
        )
    return validate_document(read_yaml(path), WorldConfig, str(path))


def world_services(world: WorldConfig) -> WorldServices:
    """The engine's runner of a world: items mapped on dask, every random stream drawn from the world's own seed,
    the stages' simulator (it names an unstable episode)."""
    return WorldServices(map=map_items, rng=functools.partial(item_rng, world.seed), simulate=simulate_item)


def measure_world(world: WorldConfig, label_prob: LabelProbParams, label_force: LabelForceParams) -> Recording:
    """`physics.world.build_world` run by the engine (`world_services`), its oracle labelled as the sim labels are."""
    try:
        return build_world(
            world,
            scene_config(world.scene),
            label_prob.model_dump(exclude={"touch_gate"}),
            label_force.model_dump(),
            world_services(world),
        )
    except WorldError as exc:
        raise ParamsError(str(exc)) from None
