"""The evaluator's start state on a run recorded mid-motion (start5, issue 12).

A closed-loop run whose recording starts mid-motion (dev seed 8080, case 1, its trapezoid
recorded from sample 900, the joint braking there) is simulated by the independent held-out
simulator (tests/heldout/sim.py: RK4 at 0.1 ms, its own sampled controller with its own
history) from the true plant without noise. The evaluator restarts the loop at the first sample
with no history: its start speed must be the plant's (the zero-phase filter's edge read it
3.4 % low, floor5), and its answer to the start, with the true parameters, must be no larger
than the complete model's error on the rest of the run. The floor's synthetic rig, run on the
same start, must score what the independent rig scores (like for like).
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
from planner.ident.evaluation import _Evaluator, _loop, _prepare, _Prepared, _speed
from planner.ident.noise_floor import _RIG_SUBSTEPS, _synthetic
from planner.ident.plant import PlantParams
from planner.ident.verdict import _identify, split_runs

SEED = 8080  # a development seed: its case 1 is where floor5 measured the start transient
CASE = 1  # none, EMPS-like force drive, closed loop, recording starts mid-motion


@dataclass(frozen=True)
class _Start:
    case: Case
    ls: LogSet
    true: PlantParams
    ev: _Evaluator
    cutoff_hz: float
    run: RunPlan
    clean: _Prepared  # the independent rig's noise-free log of ``run``, prepared
    v_true: float  # the plant's joint speed at the first recorded sample, log units/s


@pytest.fixture(scope="module")
def start(tmp_path_factory: pytest.TempPathFactory) -> _Start:
    out = tmp_path_factory.mktemp("heldout_start")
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
    run = next(r for r in case.runs if r.record_from > 0 and r.kind == "trapezoid")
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
    # the true speed in the log's units: the recorded position is the motor angle read in them
    q_per_rad = (float(rec.position[-1]) - float(rec.position[0])) / (
        float(rec.theta_m_rad[-1]) - float(rec.theta_m_rad[0])
    )
    v_true = float(rec.omega_m_rad_per_s[0]) * q_per_rad
    pr = _prepare(ls, clean, cutoff, ls.position_quantum * cutoff, 10**9)
    ev = _Evaluator(ls, _loop(ls), cutoff)
    return _Start(case, ls, true, ev, cutoff, run, pr, v_true)


def test_the_start_speed_is_the_plants(start: _Start) -> None:
    """Within 1 % of the plant's speed (measured 0.00 %; the quantised encoder's counts and the
    profile's jerk are what is left), where the zero-phase filter's edge is over 2 % off (its
    padding takes the braking for a constant speed; measured 3.4 % low)."""
    assert abs(start.v_true) > 0.01  # the run really starts in motion
    assert start.clean.v0s[0] == pytest.approx(start.v_true, rel=0.01)
    assert abs(_speed(start.clean.run, start.cutoff_hz)[0] / start.v_true - 1.0) > 0.02


def test_the_start_transient_is_no_larger_than_the_rest(start: _Start) -> None:
    """The true parameters' force error over the loop's first 50 ms is no larger than over the
    rest of the run: the evaluator's restart adds no transient of its own (with the filter's
    start it was 9.6 N rms there against 0.23 N after, floor5)."""
    e = start.ev.error(start.true, start.clean)
    k = round(0.05 / start.clean.run.dt_s)
    head = float(np.sqrt(np.mean(e[:k] ** 2)))
    rest = float(np.sqrt(np.mean(e[k:] ** 2)))

    assert head <= rest


def test_the_floor_rig_scores_the_independent_rigs_start(start: _Start) -> None:
    """Like for like: the floor's synthetic rig started where the evaluator starts the real run,
    scored with the true parameters, gives within 10 % of what the independent rig's
    noise-free log scores (before: 0.90 N against 1.24 N, floor5)."""
    independent = start.ev.gap(start.true, (start.clean,))
    synth = _synthetic(
        start.ls,
        start.ev,
        start.true,
        start.clean,
        np.random.default_rng(3),
        0.0,
        0.0,
        _RIG_SUBSTEPS,
    )
    pr = _prepare(
        start.ls, synth, start.cutoff_hz, start.ls.position_quantum * start.cutoff_hz, 10**9
    )
    ours = start.ev.gap(start.true, (pr,))

    assert ours == pytest.approx(independent, rel=0.10)
