"""Planted-effect sweep (docs/diagnose.md): every library effect alone at 1.5x-10x the noise, and in pairs.

The worlds are the hidden worlds of `tests/diagnose/hidden.py` (generators written independently of the
library's formulas); only the tracking noise sigma changes, so that the planted effect's RMS contribution
(after rest removal and one refitted global gain, `hidden.contribution`) is `strength` x sigma. The shape
of each effect is its hidden world's; its size relative to the noise is what the sweep varies. (The noise
floor the engine estimates is sigma through the rest subtraction, about 1.06 sigma for 8-9 rest frames.)

Cases (the first two are what users meet, not only what the hidden worlds' noise scaling reaches):

- world: pipeline worlds (`tests/diagnose/worlds.py`: worlds/clean.yaml through the `measure` and `replay`
  stages on the default params, the simulator's episodes and the replay's loads), WORLD_CASES on WORLD_SEEDS:
  partial slip over its physical range (mu 0.3-1.5) with the clean world's tools, mu 0.4 on two other tool
  sets, and nothing planted. Their strength is measured, sqrt((model / floor)^2 - 1).
- physical: PHYSICAL, an effect's own parameter over its physical range at the real tracking noise, in the
  episode style where it acts ("drag": partial slip at mu 0.3-1.5, and stiffening in the same episodes).
- single: one effect alone, at STRENGTHS x sigma, seeds SEEDS. Besides the nine library worlds, two
  look-alikes on slow smooth loads: a short-tau viscoelastic (hidden's "confusable", to first order a
  Kelvin-Voigt lag) and the Kelvin-Voigt lag itself ("hysteresis-smooth").
- pair: two effects at once, in one episode style (broad if either needs it, else strong, else sharp; the
  long session gaps if either is drift), sigma set so the weaker of the two alone is PAIR_STRENGTH x sigma.
  All 36 pairs of the nine library effects on seed 0; the look-alike pairs (LOOKALIKE_PAIRS: the most
  collinear planted shapes) and the smooth lag pair on every seed of SEEDS.

Outcome of a case (`classify`), from diagnose's accepted list and ambiguous pairs:

- WRONG: some accepted effect was not planted (first or later). The one failure the requirement forbids:
  a confident wrong name. A look-alike absorbing a planted effect is WRONG too when it is *accepted*; it
  is allowed only as "ambiguous" (the engine then accepts neither).
- correct: the first accepted effect is planted (pairs: every accepted effect is planted; `both` if all
  planted effects are accepted).
- ambiguous: nothing wrong accepted and the search stopped on an ambiguous step that names a planted
  effect (with its look-alike). `ambiguous-other`: an ambiguous step without any planted effect (no
  confident name, but not the planted one either: reported, and the tests treat it as a failure).
- missed: nothing accepted, nothing ambiguous. Not a wrong name; expected at 1.5x for effects whose
  signature is spread thin, and reported as the per-strength detection rate. Singles from DETECT_FROM x
  sigma on, and physical / world cases whose planted contribution is that large, must be detected.
- a null world (nothing planted) is correct when nothing is named.

Seeds: SEEDS and WORLD_SEEDS are the reported ones; the engine's rules were worked out on hidden seeds 0-2
and world seeds 101 and 202 (the mu 0.4 clean-world case, in the default run's slice). `--seeds` / `--world-seeds` run
any others.

    python -m tests.diagnose.sweep --out docs/diagnose-sweep.md [--jobs N] [--quick] [--kinds world,physical]
        [--seeds 3,4,5,6,7] [--world-seeds 303,404,505,606,707]

runs the full sweep (deterministic; `--jobs` processes give the same output in the same order) and writes
the confusion matrix and the detection rates as markdown, and one JSON line per case in `data/NAME.jsonl`
beside it (written as the cases finish; `--resume` reuses it).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tests.diagnose import hidden as H

#: the nine library effects the engine can name (noise is the floor, not a candidate)
LIBRARY = (
    "stiffening",
    "viscoelastic",
    "hysteresis",
    "partial-slip",
    "coupling",
    "dilation",
    "edge-clamp",
    "drift",
    "gain",
)
STRENGTHS = (1.5, 3.0, 10.0)  # planted RMS contribution / sigma
#: the reported sweep's seeds. Development (the engine's rules were worked out on them, nothing reported):
#: hidden worlds 0-2, pipeline worlds 101 and 202 (the mu 0.4 clean-world case)
SEEDS = (3, 4, 5, 6, 7)
WORLD_SEEDS = (303, 404, 505, 606, 707)
PAIR_STRENGTH = 3.0  # the weaker effect of a pair, alone, in sigma
DETECT_FROM = 3.0  # singles from this strength on must be detected (named first or ambiguous with a look-alike)
LONG_GAP = (1800.0, 2400.0)

#: single-effect worlds: the library's hidden worlds and two look-alikes on slow smooth loads
SINGLES: dict[str, dict[str, Any]] = {
    **{n: {k: v for k, v in H.WORLDS[n].items() if k in ("planted", "style", "gap")} for n in LIBRARY},
    "viscoelastic-smooth": {"planted": H.WORLDS["confusable"]["planted"], "style": "smooth"},
    # the Kelvin-Voigt lag of the same size: c = g tau_r of the short-tau solid above
    "hysteresis-smooth": {"planted": [("hysteresis", {"c": 0.027})], "style": "smooth"},
}


#: physical strengths: the effect's own parameter over its physical range, at the hidden worlds' real tracking
#: noise (H.SIGMA), in the episode style where it acts (partial slip needs drags that load F_t near mu F_n)
PHYSICAL: dict[str, tuple[str, list[dict[str, float]]]] = {
    "partial-slip": ("drag", [{"mu": m} for m in (0.3, 0.5, 0.8, 1.0, 1.5)]),
    # the look-alike in the same episodes: must never be named partial slip with confidence either
    "stiffening": ("drag", [{"u_max": u, "e_max": u} for u in (3e-4, 1e-3)]),
}
#: pipeline worlds (tests/diagnose/worlds.py: worlds/clean.yaml run by measure and replay, default params):
#: (tool set, hidden effects), every one on WORLD_SEEDS
WORLD_CASES: list[tuple[str, list[tuple[str, dict[str, float]]]]] = [
    *[("mixed", [("partial-slip", {"mu": m})]) for m in (0.3, 0.4, 0.6, 1.0, 1.5)],
    ("scrapers", [("partial-slip", {"mu": 0.4})]),
    ("crayons-peelers", [("partial-slip", {"mu": 0.4})]),
    ("mixed", []),
    *[("mixed-model-pads", [("partial-slip", {"mu": m})]) for m in (0.3, 0.6, 1.0)],
]


@dataclass(frozen=True)
class Case:
    kind: str  # "single" | "pair" | "physical" | "world"
    world: str  # SINGLES key, or "a+b"
    seed: int
    strength: float  # single: the planted RMS / sigma; pair: the weaker one's; physical, world: the case's index
    planted: tuple[tuple[str, tuple[tuple[str, float], ...]], ...]
    style: str  # the hidden episodes' style; world: the tool set (worlds.TOOL_SETS)
    gap: tuple[float, float] = (20.0, 60.0)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.planted)

    @property
    def id(self) -> str:
        if self.kind in ("physical", "world"):
            params = "-".join(f"{k}{v:g}" for _, p in self.planted for k, v in p) or "none"
            return f"{self.kind}-{self.world}-{self.style}-{params}-seed{self.seed}"
        return f"{self.world}-x{self.strength:g}-seed{self.seed}"

    def spec(self) -> dict[str, Any]:
        return {
            "planted": [(n, dict(p)) for n, p in self.planted],
            "style": self.style,
            "gap": self.gap,
            "n_episodes": None,
        }


def _frozen(
    planted: Iterable[tuple[str, Mapping[str, float]]],
) -> tuple[tuple[str, tuple[tuple[str, float], ...]], ...]:
    return tuple((n, tuple(sorted(p.items()))) for n, p in planted)


def single(world: str, strength: float, seed: int) -> Case:
    spec = SINGLES[world]
    return Case(
        "single", world, seed, strength, _frozen(spec["planted"]), spec["style"], tuple(spec.get("gap", (20.0, 60.0)))
    )


def physical(name: str, params: Mapping[str, float], seed: int) -> Case:
    """One effect at a physical strength (its own param), at the real tracking noise."""
    style = PHYSICAL[name][0]
    return Case("physical", name, seed, 0.0, _frozen([(name, params)]), style)


def world(tools: str, planted: Sequence[tuple[str, Mapping[str, float]]], seed: int) -> Case:
    """A pipeline world: the clean world with `planted` hidden, one tool set, one world seed."""
    name = "+".join(n for n, _ in planted) or "null"
    return Case("world", name, seed, 0.0, _frozen(planted), tools)


def pair(a: str, b: str, seed: int, strength: float = PAIR_STRENGTH) -> Case:
    """Both effects planted at once (each with its hidden world's params), in a style that shows both."""
    if a.endswith("-smooth") or b.endswith("-smooth"):
        planted = [*SINGLES[a]["planted"], *SINGLES[b]["planted"]]
        return Case("pair", f"{a}+{b}", seed, strength, _frozen(planted), "smooth")
    styles = {H.WORLDS[n]["style"] for n in (a, b)}
    style = "broad" if "broad" in styles else "strong" if "strong" in styles else "sharp"
    gap = LONG_GAP if "drift" in (a, b) else (20.0, 60.0)
    planted = [*H.WORLDS[a]["planted"], *H.WORLDS[b]["planted"]]
    return Case("pair", f"{a}+{b}", seed, strength, _frozen(planted), style, gap)


#: pairs whose planted residual shapes are most alike (|cos| >= 0.2 after the gain is projected out, seed 0:
#: coupling/edge-clamp -0.74, stiffening/coupling 0.62, viscoelastic/hysteresis 0.52, stiffening/edge-clamp
#: -0.49, partial-slip/coupling 0.35, stiffening/drift 0.22; `lookalike_cosines` recomputes them) and the
#: smooth-load lag pair
LOOKALIKE_PAIRS = (
    ("coupling", "edge-clamp"),
    ("stiffening", "coupling"),
    ("viscoelastic", "hysteresis"),
    ("stiffening", "edge-clamp"),
    ("partial-slip", "coupling"),
    ("stiffening", "drift"),
)
SMOOTH_PAIR = ("viscoelastic-smooth", "hysteresis-smooth")


def world_cases(seeds: Sequence[int] = WORLD_SEEDS) -> list[Case]:
    return [world(tools, planted, seed) for tools, planted in WORLD_CASES for seed in seeds]


def physical_cases(seeds: Sequence[int] = SEEDS) -> list[Case]:
    return [physical(n, p, seed) for n, (_, values) in PHYSICAL.items() for p in values for seed in seeds]


def full_cases(seeds: Sequence[int] = SEEDS, world_seeds: Sequence[int] = WORLD_SEEDS) -> list[Case]:
    """The slow sweep, in this order (a sweep cut short, `--partial`, has run the first ones): the pipeline
    worlds (WORLD_CASES on WORLD_SEEDS), the physical strengths (PHYSICAL), every single world at 3 and 10 x
    sigma and every seed, then 1.5 x sigma, the look-alike pairs (LOOKALIKE_PAIRS and the smooth one) on
    every seed; the other pairs of library effects on the first seed."""
    cases = [*world_cases(world_seeds), *physical_cases(seeds)]
    cases += [single(w, s, seed) for s in (3.0, 10.0, 1.5) for w in SINGLES for seed in seeds]
    cases += [pair(a, b, seed) for a, b in (*LOOKALIKE_PAIRS, SMOOTH_PAIR) for seed in seeds]
    cases += [pair(a, b, seeds[0]) for a, b in itertools.combinations(LIBRARY, 2) if (a, b) not in LOOKALIKE_PAIRS]
    return cases


def quick_cases() -> list[Case]:
    """The default run's subset: where a confident wrong name was found, or is most likely.

    The mu 0.4 clean-world case: the clean pipeline world with partial slip at mu 0.4, world seed 101 (stiffening
    was accepted alone; seed 202 is in the slow sweep's development cases). The smooth-load lag look-alike at the
    strongest strength (data clean enough to tempt a confident choice between two shapes that are collinear to
    first order); dilation at 10 x sigma (its fit ended on a bound with the 6 x 6 starting grid, and edge-clamp
    took the misfit); the gain at 10 x sigma (a search of its four params stopped short, and stiffening took the
    leftover, before its scales were solved in closed form). Pairs are in the slow sweep; the backfit's order
    search has a unit test.
    """
    return [
        single("viscoelastic-smooth", 10.0, 0),
        single("dilation", 10.0, 0),
        single("gain", 10.0, 0),
        world("mixed", [("partial-slip", {"mu": 0.4})], 101),
    ]


# --- building the world ----------------------------------------------------------------------------
def contributions(case: Case) -> dict[str, float]:
    """Each planted effect's RMS contribution alone, in units of hidden.SIGMA, in this case's episodes."""
    if case.kind == "world":
        return {}  # measured from the diagnosis (`world_contribution`): the world's own noise is the unit
    base = case.spec()
    out = {}
    for name, params in case.planted:
        c = H.contribution("null", case.seed, **{**base, "planted": [(name, dict(params))]})
        out[name] = c["rms_over_sigma"]
    return out


def sigma_of(case: Case, contrib: Mapping[str, float]) -> float:
    """The tracking noise that puts the (weaker) planted effect at `case.strength` x sigma; physical strengths
    and pipeline worlds keep the real noise."""
    if case.kind in ("physical", "world"):
        return H.SIGMA
    return H.SIGMA * min(contrib.values()) / case.strength


def world_contribution(case: Case, rmse: Mapping[str, float]) -> dict[str, float]:
    """A pipeline world's planted contribution in floors: sqrt((model RMSE / floor)^2 - 1), the excess of the
    model's held-out error over the noise (the hidden worlds' measure uses the generator's own noise-free field)."""
    ratio = rmse["model"] / rmse["noise_floor"] if rmse["noise_floor"] > 0 else 0.0
    excess = float(np.sqrt(max(ratio * ratio - 1.0, 0.0)))
    return {n: excess for n in case.names}


def episodes(case: Case, sigma: float) -> list[Any]:
    import physics.diagnose as engine

    if case.kind == "world":
        from tests.diagnose import worlds

        return worlds.world_episodes(worlds.world_doc([(n, dict(p)) for n, p in case.planted], case.seed, case.style))
    hidden = H.make_world("null", case.seed, sigma=sigma, **case.spec())
    return [
        engine.Episode(state=h.state(case.seed * 1000 + i), measured=h.measured, category=h.category, name=h.name)
        for i, h in enumerate(hidden)
    ]


def diagnose(eps: Sequence[Any], seed: int = 0, pads: Any = None) -> dict[str, Any]:
    """The engine as the stage runs it (default config), nothing on, the library's registry; `pads`: the
    replay's pad spread (pipeline worlds; the hidden worlds' states carry their own pads)."""
    import physics.diagnose as engine
    from physics.effects import BUILTIN
    from physics.sensor import FilterConfig

    return engine.diagnose(
        list(eps),
        current=[],
        registry=BUILTIN,
        filters=FilterConfig.off(),
        config=engine.DiagnoseConfig(seed=seed),
        pads=pads,
    )


# --- the outcome -----------------------------------------------------------------------------------
@dataclass
class Outcome:
    case: Case
    verdict: str  # correct | ambiguous | ambiguous-other | missed | WRONG
    first: str  # the first accepted effect, "ambiguous" or "none"
    accepted: list[str]
    ambiguous: list[list[str]]
    wrong: list[str]  # accepted effects that were not planted
    contrib: dict[str, float]
    sigma: float
    rmse: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def detected(self) -> bool:
        return self.verdict in ("correct", "ambiguous")

    @property
    def must_detect(self) -> bool:
        """Singles from DETECT_FROM x sigma on; physical strengths and worlds whose planted contribution is
        that large (a null world has nothing to detect)."""
        if self.case.kind == "single":
            return self.case.strength >= DETECT_FROM
        if self.case.kind in ("physical", "world"):
            return bool(self.contrib) and min(self.contrib.values()) >= DETECT_FROM
        return False

    def row(self) -> dict[str, Any]:
        d = asdict(self)
        d["case"] = {**asdict(self.case), "id": self.case.id}
        return d


def outcome_of(row: Mapping[str, Any]) -> Outcome:
    """An Outcome back from its JSON row (the resumable sweep's store)."""
    c = dict(row["case"])
    c.pop("id")
    case = Case(
        c["kind"],
        c["world"],
        c["seed"],
        c["strength"],
        tuple((n, tuple((k, v) for k, v in p)) for n, p in c["planted"]),
        c["style"],
        tuple(c["gap"]),
    )
    fields = {k: v for k, v in row.items() if k not in ("case", "seconds")}
    return Outcome(case, **fields, seconds=row.get("seconds", 0.0))


def classify(
    planted: Sequence[str], accepted: Sequence[str], ambiguous: Sequence[Sequence[str]]
) -> tuple[str, str, list[str]]:
    """(verdict, first named, wrong names) of one diagnosis of a world with `planted` effects."""
    wrong = [n for n in accepted if n not in planted]
    if wrong:
        return "WRONG", accepted[0], wrong
    if accepted:
        return "correct", accepted[0], []
    named = {n for group in ambiguous for n in group}
    if not planted and not named:
        return "correct", "none", []  # nothing planted, nothing named
    if named:
        return ("ambiguous" if named & set(planted) else "ambiguous-other"), "ambiguous", []
    return "missed", "none", []


def run_case(case: Case) -> Outcome:
    t0 = time.perf_counter()
    contrib = contributions(case)
    sigma = sigma_of(case, contrib)
    pads = None
    if case.kind == "world":
        from tests.diagnose import worlds

        pads = worlds.pad_spread()
    res = diagnose(episodes(case, sigma), pads=pads)
    if case.kind == "world":
        contrib = world_contribution(case, res["heldout_rmse"])
    verdict, first, wrong = classify(case.names, res["accepted"], res["ambiguous"])
    return Outcome(
        case,
        verdict,
        first,
        list(res["accepted"]),
        [list(p) for p in res["ambiguous"]],
        wrong,
        contrib,
        sigma,
        dict(res["heldout_rmse"]),
        time.perf_counter() - t0,
    )


def run_cases(cases: Sequence[Case], jobs: int = 1) -> Iterator[Outcome]:
    """Outcomes in the order of `cases`, whatever the number of worker processes, as they come."""
    if jobs <= 1:
        yield from map(run_case, cases)
        return
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(jobs) as pool:
        yield from pool.imap(run_case, cases, chunksize=1)


# --- the report ------------------------------------------------------------------------------------
def _table(head: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


def report(outcomes: Sequence[Outcome], wall: float | None = None, command: str = "") -> str:
    singles = [o for o in outcomes if o.case.kind == "single"]
    pairs = [o for o in outcomes if o.case.kind == "pair"]
    lines = [
        "# Planted-effect sweep: the confusion matrix",
        "",
        "Generated by `tests/diagnose/sweep.py` (do not edit by hand)" + (f": `{command}`" if command else "") + ".",
    ]
    if wall is not None:
        lines.append(f"{len(outcomes)} diagnoses, {wall:.0f} s of one core in all (the sum of the cases' times).")
    verdicts = Counter(o.verdict for o in outcomes)
    lines += [
        "",
        "Outcomes: "
        + ", ".join(f"{k} {verdicts[k]}" for k in ("correct", "ambiguous", "ambiguous-other", "missed", "WRONG"))
        + ".",
        "",
    ]
    if singles:
        cols = [*LIBRARY, "ambiguous", "none"]
        worlds = list(dict.fromkeys(o.case.world for o in singles))
        counts = {w: Counter(o.first for o in singles if o.case.world == w) for w in worlds}
        strengths = sorted({o.case.strength for o in singles})
        seeds = sorted({o.case.seed for o in singles})
        lines += [
            "## One effect planted",
            "",
            f"Rows: the planted effect; columns: what diagnose named first (its first accepted effect), "
            f'"ambiguous" (the search stopped on an ambiguous step) or nothing; strengths '
            f"{', '.join(f'{s:g}' for s in strengths)} x sigma, seeds {', '.join(map(str, seeds))}. "
            f"The diagonal is right; an entry off it in a library column is a confident wrong name.",
            "",
        ]
        lines += _table(["planted \\ named first", *cols], ([w, *[counts[w][c] or "·" for c in cols]] for w in worlds))
        amb = Counter(tuple(sorted({n for g in o.ambiguous for n in g})) for o in singles if o.first == "ambiguous")
        if amb:
            lines += [
                "",
                "Ambiguous steps: " + "; ".join(f"{{{', '.join(k)}}} x{v}" for k, v in sorted(amb.items())) + ".",
            ]
        lines += ["", "Detection (planted named first or ambiguous with its look-alike), by strength:", ""]
        rows = []
        for w in worlds:
            row = [w]
            for s in strengths:
                sel = [o for o in singles if o.case.world == w and o.case.strength == s]
                row.append(f"{sum(o.detected for o in sel)}/{len(sel)}" if sel else "·")
            rows.append(row)
        rows.append(
            [
                "all",
                *[
                    f"{sum(o.detected for o in singles if o.case.strength == s)}/"
                    f"{sum(1 for o in singles if o.case.strength == s)}"
                    for s in strengths
                ],
            ]
        )
        lines += _table(["planted", *[f"{s:g} x sigma" for s in strengths]], rows)
        extra = [o for o in singles if len(o.accepted) > 1 or o.wrong]
        if extra:
            lines += [
                "",
                "Singles with more than one accepted effect: "
                + "; ".join(f"{o.case.id}: {o.accepted}" for o in extra)
                + ".",
            ]
    if pairs:
        worlds = list(dict.fromkeys(o.case.world for o in pairs))
        lines += [
            "",
            "## Two effects planted at once",
            "",
            f"Both planted, the weaker alone at {PAIR_STRENGTH:g} x sigma (the other's strength in the "
            "last column, mean over seeds). `both`: both accepted; `one`: one accepted and nothing wrong; "
            "`ambiguous`: stopped ambiguous on a planted effect before accepting any; WRONG: an accepted "
            "effect that was not planted.",
            "",
        ]
        rows = []
        for w in worlds:
            sel = [o for o in pairs if o.case.world == w]
            c = Counter(
                "both"
                if o.verdict == "correct" and set(o.accepted) == set(o.case.names)
                else "one"
                if o.verdict == "correct"
                else o.verdict
                for o in sel
            )
            ambs = sorted({"/".join(sorted(g)) for o in sel for g in o.ambiguous})
            ratio = sum(max(o.contrib.values()) / min(o.contrib.values()) for o in sel) / len(sel)
            rows.append(
                [
                    w,
                    sel[0].case.style,
                    c["both"] or "·",
                    c["one"] or "·",
                    c["ambiguous"] or "·",
                    c["ambiguous-other"] or "·",
                    c["missed"] or "·",
                    c["WRONG"] or "·",
                    ", ".join(ambs) or "·",
                    f"{PAIR_STRENGTH * ratio:.1f}",
                ]
            )
        lines += _table(
            [
                "planted",
                "style",
                "both",
                "one",
                "ambiguous",
                "ambiguous-other",
                "missed",
                "WRONG",
                "ambiguous pairs reported",
                "stronger (x sigma)",
            ],
            rows,
        )
    lines += _grouped(outcomes)
    required = [o for o in outcomes if o.must_detect]
    if required:
        hit = sum(o.detected for o in required)
        lines += [
            "",
            f"**Detection where the planted effect is >= {DETECT_FROM:g} x sigma** (singles at >= "
            f"{DETECT_FROM:g} x sigma; physical strengths and pipeline worlds by their measured contribution): "
            f"{hit}/{len(required)} ({100.0 * hit / len(required):.1f} %).",
        ]
    wrong = [o for o in outcomes if o.verdict in ("WRONG", "ambiguous-other")]
    lines += ["", "## Failures", ""]
    lines += [f"- {o.case.id}: {o.verdict}, accepted {o.accepted}, ambiguous {o.ambiguous}" for o in wrong] or ["None."]
    return "\n".join(lines) + "\n"


def _grouped(outcomes: Sequence[Outcome]) -> list[str]:
    """The physical-strength and pipeline-world cases: one row per case over its seeds."""
    lines: list[str] = []
    heads = {
        "physical": (
            "## Physical strengths (hidden worlds, real tracking noise)",
            "The effect's own parameter over its physical range at sigma = 20 um; `x sigma`: the "
            "planted contribution (min-max over seeds).",
        ),
        "world": (
            "## Pipeline worlds (worlds/clean.yaml through measure and replay, default params)",
            "`tests/diagnose/worlds.py`: the simulator's episodes, the world's hidden effects, the "
            "replay's loads; `x floor`: the planted contribution sqrt((model / floor)^2 - 1).",
        ),
    }
    for kind, (title, text) in heads.items():
        sel = [o for o in outcomes if o.case.kind == kind]
        if not sel:
            continue
        groups: dict[tuple[str, str, Any], list[Outcome]] = {}
        for o in sel:
            groups.setdefault((o.case.world, o.case.style, o.case.planted), []).append(o)
        rows = []
        for (w, style, planted), os_ in groups.items():
            c = Counter(o.verdict for o in os_)
            first = Counter(o.first for o in os_)
            amb = sorted({"/".join(g) for o in os_ for g in o.ambiguous})
            contrib = [min(o.contrib.values()) for o in os_ if o.contrib]
            size = f"{min(contrib):.1f}-{max(contrib):.1f}" if contrib else "·"
            params = ", ".join(f"{k} {v:g}" for _, p in planted for k, v in p) or "nothing planted"
            rows.append(
                [
                    w,
                    style,
                    params,
                    ", ".join(str(o.case.seed) for o in os_),
                    size,
                    ", ".join(f"{k} {v}" for k, v in sorted(first.items())),
                    *[c[k] or "·" for k in ("correct", "ambiguous", "ambiguous-other", "missed", "WRONG")],
                    ", ".join(amb) or "·",
                ]
            )
        lines += ["", title, "", text, ""]
        lines += _table(
            [
                "planted",
                "style / tools",
                "params",
                "seeds",
                "x sigma" if kind == "physical" else "x floor",
                "named first",
                "correct",
                "ambiguous",
                "ambiguous-other",
                "missed",
                "WRONG",
                "ambiguous pairs",
            ],
            rows,
        )
    return lines


def lookalike_cosines(seed: int = 0) -> dict[tuple[str, str], float]:
    """|cos| of two planted residual shapes (gain projected out, rest removed) in their pair's episodes."""
    out = {}
    for a, b in itertools.combinations(LIBRARY, 2):
        case = pair(a, b, seed)
        vs: dict[str, list[np.ndarray]] = {a: [], b: []}
        bs = []
        for ld in H.session(seed, case.style, None, case.gap):
            f = H.base_field(ld)
            bs.append(H._rest_removed(f, ld.phase).ravel())
            for n, p in case.planted:
                vs[n].append(H._rest_removed(H.planted_field(ld, [(n, dict(p))]) / H.GAIN - f, ld.phase).ravel())
        base = np.concatenate(bs)
        va, vb = (np.concatenate(vs[n]) for n in (a, b))
        va, vb = va - (va @ base) / (base @ base) * base, vb - (vb @ base) / (base @ base) * base
        out[(a, b)] = float(va @ vb / np.linalg.norm(va) / np.linalg.norm(vb))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.diagnose.sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/diagnose-sweep.md"))
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="only the default run's subset")
    ap.add_argument("--only", default="", help="comma-separated world names (singles or a+b pairs)")
    ap.add_argument("--kinds", default="", help="comma-separated case kinds: world, physical, single, pair")
    ap.add_argument("--seeds", default="", help="comma-separated seeds of the hidden worlds (default: SEEDS)")
    ap.add_argument("--world-seeds", default="", help="comma-separated pipeline world seeds (default: WORLD_SEEDS)")
    ap.add_argument(
        "--resume",
        action="store_true",
        help="reuse the outcomes already in the .jsonl store (data/ beside OUT; the same cases give the same outcomes)",
    )
    ap.add_argument(
        "--partial", action="store_true", help="run nothing: report the cases already in the store (a sweep cut short)"
    )
    args = ap.parse_args(argv)
    ints = lambda text, default: tuple(int(v) for v in text.split(",")) if text else default  # noqa: E731
    cases = quick_cases() if args.quick else full_cases(ints(args.seeds, SEEDS), ints(args.world_seeds, WORLD_SEEDS))
    if args.kinds:
        kinds = set(args.kinds.split(","))
        cases = [c for c in cases if c.kind in kinds]
    if args.only:
        keep = set(args.only.split(","))
        cases = [c for c in cases if c.world in keep]
    store = args.out.parent / "data" / args.out.with_suffix(".jsonl").name  # the data beside the docs, docs/data/
    store.parent.mkdir(parents=True, exist_ok=True)
    done: dict[str, Outcome] = {}
    if args.resume and store.exists():
        for line in store.read_text().splitlines():
            o = outcome_of(json.loads(line))
            done[o.case.id] = o
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.partial:
        cases = [c for c in cases if c.id in done]
    todo = [c for c in cases if c.id not in done]
    t0 = time.perf_counter()
    with store.open("a" if args.resume or args.partial else "w") as fh:
        for o in run_cases(todo, args.jobs):
            done[o.case.id] = o
            fh.write(json.dumps(o.row(), sort_keys=True) + "\n")
            fh.flush()
            print(
                f"{o.case.id:40s} {o.verdict:16s} accepted={o.accepted} ambiguous={o.ambiguous} {o.seconds:.1f}s",
                flush=True,
            )
    wall = time.perf_counter() - t0
    outcomes = [done[c.id] for c in cases]
    cpu = sum(o.seconds for o in outcomes)
    command = "python -m tests.diagnose.sweep " + " ".join(argv if argv is not None else sys.argv[1:])
    args.out.write_text(report(outcomes, cpu, command.strip()))
    bad = sum(o.verdict == "WRONG" for o in outcomes)
    print(
        f"{len(outcomes)} cases ({len(todo)} run now in {wall:.0f} s, {cpu:.0f} s in all); WRONG {bad}; "
        f"wrote {args.out}"
    )
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
