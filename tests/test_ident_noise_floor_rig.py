"""The noise floor's synthetic rig against an independent rig (floor5, issue 12).

A closed-loop run that starts at rest, simulated by the held-out simulator (tests/heldout/sim.py:
RK4 at 0.1 ms, its own sampled controller) with the true plant and no noise, is scored by our
evaluator with the true parameters. The floor's synthetic rig (planner/ident/noise_floor.py),
given the same true parameters and the log, must score within 5 % of that: it stands for a
continuous rig. At the 4× substeps it had before floor5 it scored less (the evaluator's own
discretisation error against a finer rig, first order in the step, hidden by the 1.5× margin).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from heldout.cases import Case, RunPlan, draw_cases
from heldout.generate import write_case
from heldout.sim import simulate

from planner.ident.description import LogRun, LogSet, load_logset
from planner.ident.evaluation import _Evaluator, _loop, _prepare, _Prepared
from planner.ident.noise_floor import _RIG_SUBSTEPS, _synthetic
from planner.ident.plant import PlantParams
from planner.ident.verdict import _identify, split_runs

SEED = 8080  # a development seed: its case 1 is where verdict4 measured the floor's bias
CASE = 1  # none, EMPS-like force drive, closed loop


@dataclass(frozen=True)
class _Rig:
    case: Case
    ls: LogSet
    true: PlantParams
    ev: _Evaluator
    cutoff_hz: float
    run: RunPlan
    clean: _Prepared  # the independent rig's noise-free log of ``run``, prepared


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> _Rig:
    out = tmp_path_factory.mktemp("heldout_floor")
    (case,) = draw_cases(SEED, [CASE])
    assert case.effect == "none" and case.plant.coupling == "rigid"
    write_case(case, out, SEED)
    ls = load_logset(out / "sets" / case.name / "description.yaml")
    p = case.plant
    n = p.ratio
    fr = p.friction_motor.plus(p.friction_load)
    true = PlantParams(
        mass=(p.J_motor_kg_m2 + p.J_load_kg_m2) * n * n,
        coulomb_pos=fr.coulomb_pos_Nm * n,
        coulomb_neg=fr.coulomb_neg_Nm * n,
        viscous_pos=fr.viscous_pos_Nm_s_per_rad * n * n,
        viscous_neg=fr.viscous_neg_Nm_s_per_rad * n * n,
        stiction=fr.static(1.0) * n,
    )
    fit, _, _ = split_runs(ls)
    _, asym, _ = _identify(ls, fit)
    cutoff = asym.cutoff_hz
    run = next(r for r in case.runs if r.record_from == 0 and r.kind == "sine")
    assert run.reference is not None
    lr: LogRun = next(r for r in ls.runs if r.path.name == run.file)
    rec = simulate(
        case.plant,
        case.sensor,
        sample_period_s=case.sample_period_s,
        n_samples=run.n,
        rng=np.random.default_rng(0),
        reference=case.sensor.read(run.theta0_rad, run.theta0_rad, n) + run.reference,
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
    return _Rig(case, ls, true, ev, cutoff, run, pr)


def _rig_gap(r: _Rig, rig_substeps: int) -> float:
    synth = _synthetic(
        r.ls, r.ev, r.true, r.clean, np.random.default_rng(3), 0.0, 0.0, rig_substeps
    )
    pr = _prepare(r.ls, synth, r.cutoff_hz, r.ls.position_quantum * r.cutoff_hz, 10**9)
    return r.ev.gap(r.true, (pr,))


def test_the_rig_scores_what_an_independent_rig_scores(rig: _Rig) -> None:
    """A run that starts at rest (no start-speed estimate involved): the rig at
    :data:`_RIG_SUBSTEPS` scores within 5 % of the independent rig; at 4× (before floor5) it
    scored less by more than 5 % (the kernel's discretisation error, first order in the step)."""
    independent = rig.ev.gap(rig.true, (rig.clean,))
    assert _rig_gap(rig, _RIG_SUBSTEPS) == pytest.approx(independent, rel=0.05)
    assert _rig_gap(rig, 4) < 0.95 * independent
