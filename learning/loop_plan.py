"""The loop's decisions, with no I/O (`scf loop run`, docs/closing-the-gap.md "The loop in one command").

What the next step is, when the loop stops and whether a near-miss step is kept. The step comes from the
diagnosis alone (its accepted effects, its sized remedies, its near-misses) and the loop's params (the step
limit, whether near-misses are tried): never from a contact score, so the loop's path is fixed before any
model is scored. The one rule that reads scores is the keep rule of a near-miss step, which is a trial by
definition: kept only if it lowers the held-out marker error and improves the contact field.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

StepKind = Literal["changes", "near-miss"]
Stop = Literal["nothing new", "step limit"]


@dataclass(frozen=True)
class Diagnosis:
    """What the loop reads of a diagnose.json."""

    accepted: tuple[str, ...]
    remedies: Mapping[str, Any]  # dotted param → value, every check's remedies together
    near_misses: tuple[str, ...]  # best held-out gain first, as diagnose lists them


@dataclass(frozen=True)
class Workspace:
    """What is on in the workspace's params, and what the loop has already done."""

    effects: tuple[str, ...]
    values: Mapping[str, Any]  # the current value of each dotted param a remedy names
    remedied: frozenset[str] = frozenset()  # params an earlier step of this run set from a remedy
    tried: frozenset[str] = frozenset()  # near-misses an earlier step of this run tried and dropped


_UNSET = object()  # a remedy's param missing from the workspace's values: never equal to its value


@dataclass(frozen=True)
class Step:
    """One step: the effects to switch on and the params to set."""

    kind: StepKind
    effects: tuple[str, ...] = ()
    remedies: Mapping[str, Any] = field(default_factory=dict)

    def name(self, index: int) -> str:
        """The step's name in loop.json: its index and what it switches on."""
        what = [*self.effects, *sorted(k.rsplit(".", 1)[-1] for k in self.remedies)]
        prefix = "try-" if self.kind == "near-miss" else ""
        return f"{index}-{prefix}{'+'.join(what)}"

    def note(self) -> str:
        parts = [f"effects add {e}" for e in self.effects] + [f"{k}={v}" for k, v in self.remedies.items()]
        return ("near-miss tried: " if self.kind == "near-miss" else "diagnose's: ") + "; ".join(parts)


def new_changes(diagnosis: Diagnosis, ws: Workspace) -> Step | None:
    """The accepted effects not yet on and the remedies not yet applied, as one step (None: nothing new).

    A remedy this run has applied once is not new again when the next diagnosis sizes it a little
    differently: the loop applies each remedy once, so it cannot chase its own refits and stops."""
    effects = tuple(e for e in diagnosis.accepted if e not in ws.effects)
    remedies = {k: v for k, v in diagnosis.remedies.items() if k not in ws.remedied and ws.values.get(k, _UNSET) != v}
    return Step("changes", effects, remedies) if effects or remedies else None


def next_step(diagnosis: Diagnosis, ws: Workspace, taken: int, max_steps: int, try_near_misses: bool) -> Step | Stop:
    """The next step after `taken` steps (step 0 not counted), or why the loop stops.

    Diagnose's own findings first; only when it accepts nothing new (and the step limit allows) the best
    near-miss not yet on and not yet tried, as a step of its own."""
    if taken >= max_steps:
        return "step limit"
    if (step := new_changes(diagnosis, ws)) is not None:
        return step
    if try_near_misses:
        for name in diagnosis.near_misses:
            if name not in ws.effects and name not in ws.tried:
                return Step("near-miss", (name,))
    return "nothing new"


@dataclass(frozen=True)
class Score:
    """A step's figures the keep rule reads: diagnose's held-out marker RMSE of the model (m) and the real
    scrapers' contact F1 of sim-only and aligned (mean over the training seeds both steps have; None where
    the step has no such frames), against the truth loop.json records: the world's oracle where it has one,
    else the pseudo-labels, the truth the loop's table is judged by, so a trial is kept by the same measure."""

    heldout_rmse: float
    sim_only_f1: float | None
    aligned_f1: float | None


def keep_near_miss(before: Score, after: Score) -> tuple[bool, str]:
    """Whether a near-miss step is kept, and why: its held-out marker error must fall and the contact field
    improve, the loop's criterion: sim-only's real-scraper F1 rises and aligned's does not fall."""
    b_sim, b_al, a_sim, a_al = before.sim_only_f1, before.aligned_f1, after.sim_only_f1, after.aligned_f1
    if b_sim is None or b_al is None or a_sim is None or a_al is None:
        return False, "no real-scraper F1 to judge the contact field by"
    why = (
        f"held-out RMSE {before.heldout_rmse * 1e6:.1f} → {after.heldout_rmse * 1e6:.1f} µm, sim-only F1 "
        f"{b_sim:.3f} → {a_sim:.3f}, aligned F1 {b_al:.3f} → {a_al:.3f}"
    )
    ok = after.heldout_rmse < before.heldout_rmse and a_sim > b_sim and a_al >= b_al
    return ok, why
