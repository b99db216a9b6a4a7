"""A held-out rigid case's true plant and noise-free logs, for the tests that check the
evaluator and the noise floor against the independent simulator (``tests/heldout``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from heldout.cases import Case, RunPlan, draw_cases
from heldout.generate import write_case
from heldout.sim import Record, simulate

from planner.ident.description import LogRun, LogSet, load_logset
from planner.ident.evaluation import _Evaluator, _loop, _prepare, _Prepared
from planner.ident.plant import PlantParams
from planner.ident.verdict import _identify, split_runs


@dataclass(frozen=True)
class CleanRun:
    """One run of a held-out rigid case simulated again without noise, with what scores it."""

    case: Case
    ls: LogSet
    true: PlantParams  # the truth at the joint, motor side (the evaluator's parameters)
    ev: _Evaluator
    cutoff_hz: float
    run: RunPlan
    rec: Record  # the independent simulator's noise-free record of ``run``
    clean: _Prepared  # ``rec`` as the log of ``run``, prepared by the evaluator


def rigid_truth(case: Case) -> PlantParams:
    """The true plant of a rigid case in the evaluator's motor-side units (ratio n)."""
    assert case.plant.coupling == "rigid"
    p = case.plant
    n = p.ratio
    fr = p.friction_motor.plus(p.friction_load)
    return PlantParams(
        mass=(p.J_motor_kg_m2 + p.J_load_kg_m2) * n * n,
        coulomb_pos=fr.coulomb_pos_Nm * n,
        coulomb_neg=fr.coulomb_neg_Nm * n,
        viscous_pos=fr.viscous_pos_Nm_s_per_rad * n * n,
        viscous_neg=fr.viscous_neg_Nm_s_per_rad * n * n,
        stiction=fr.static(1.0) * n,
    )


def clean_run(out: Path, seed: int, index: int, pick: Callable[[RunPlan], bool]) -> CleanRun:
    """Write case ``index`` of ``seed`` (a `none` case with a rigid plant) into ``out``, and
    simulate its first run that ``pick`` accepts again without noise, prepared as the
    evaluator prepares the logged run (the analysis band of the fit runs' IDIM)."""
    (case,) = draw_cases(seed, [index])
    assert case.effect == "none" and case.plant.coupling == "rigid"
    write_case(case, out, seed)
    ls = load_logset(out / "sets" / case.name / "description.yaml")
    fit, _, _ = split_runs(ls)
    _, asym, _ = _identify(ls, fit)
    cutoff = asym.cutoff_hz
    run = next(r for r in case.runs if pick(r))
    assert run.reference is not None
    lr: LogRun = next(r for r in ls.runs if r.path.name == run.file)
    rec = simulate(
        case.plant,
        case.sensor,
        sample_period_s=case.sample_period_s,
        n_samples=run.n,
        rng=np.random.default_rng(0),
        reference=case.sensor.read(run.theta0_rad, run.theta0_rad, case.plant.ratio)
        + run.reference,
        controller=case.controller,
        record_from=run.record_from,
        substep_s=case.substep_s,
        theta0_rad=run.theta0_rad,
    )
    clean = dataclasses.replace(
        lr, input_raw=rec.command, force=rec.command * ls.input_gain, position=rec.position
    )
    pr = _prepare(ls, clean, cutoff, ls.position_quantum * cutoff, 10**9)
    ev = _Evaluator(ls, _loop(ls), cutoff)
    return CleanRun(case, ls, rigid_truth(case), ev, cutoff, run, rec, pr)
