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

from dataclasses import dataclass

import numpy as np
import pytest
from heldout_truth import CleanRun, clean_run

from planner.ident.evaluation import _prepare, _speed
from planner.ident.noise_floor import _RIG_SUBSTEPS, _synthetic

SEED = 8080  # a development seed: its case 1 is where floor5 measured the start transient
CASE = 1  # none, EMPS-like force drive, closed loop, recording starts mid-motion


@dataclass(frozen=True)
class _Start:
    r: CleanRun  # the trapezoid recorded mid-motion, simulated again without noise
    v_true: float  # the plant's joint speed at the first recorded sample, log units/s


@pytest.fixture(scope="module")
def start(tmp_path_factory: pytest.TempPathFactory) -> _Start:
    r = clean_run(
        tmp_path_factory.mktemp("heldout_start"),
        SEED,
        CASE,
        lambda run: run.record_from > 0 and run.kind == "trapezoid",
    )
    rec = r.rec
    # the true speed in the log's units: the recorded position is the motor angle read in them
    q_per_rad = (float(rec.position[-1]) - float(rec.position[0])) / (
        float(rec.theta_m_rad[-1]) - float(rec.theta_m_rad[0])
    )
    return _Start(r, float(rec.omega_m_rad_per_s[0]) * q_per_rad)


def test_the_start_speed_is_the_plants(start: _Start) -> None:
    """Within 1 % of the plant's speed (measured 0.00 %; the quantised encoder's counts and the
    profile's jerk are what is left), where the zero-phase filter's edge is over 2 % off (its
    padding takes the braking for a constant speed; measured 3.4 % low)."""
    assert abs(start.v_true) > 0.01  # the run really starts in motion
    assert start.r.clean.v0s[0] == pytest.approx(start.v_true, rel=0.01)
    assert abs(_speed(start.r.clean.run, start.r.cutoff_hz)[0] / start.v_true - 1.0) > 0.02


def test_the_start_transient_is_no_larger_than_the_rest(start: _Start) -> None:
    """The true parameters' force error over the loop's first 50 ms is no larger than over the
    rest of the run: the evaluator's restart adds no transient of its own (with the filter's
    start it was 9.6 N rms there against 0.23 N after, floor5)."""
    e = start.r.ev.error(start.r.true, start.r.clean)
    k = round(0.05 / start.r.clean.run.dt_s)
    head = float(np.sqrt(np.mean(e[:k] ** 2)))
    rest = float(np.sqrt(np.mean(e[k:] ** 2)))

    assert head <= rest


def test_the_floor_rig_scores_the_independent_rigs_start(start: _Start) -> None:
    """Like for like: the floor's synthetic rig started where the evaluator starts the real run,
    scored with the true parameters, gives within 10 % of what the independent rig's
    noise-free log scores (before: 0.90 N against 1.24 N, floor5)."""
    independent = start.r.ev.gap(start.r.true, (start.r.clean,))
    synth = _synthetic(
        start.r.ls,
        start.r.ev,
        start.r.true,
        start.r.clean,
        np.random.default_rng(3),
        0.0,
        0.0,
        _RIG_SUBSTEPS,
    )
    pr = _prepare(
        start.r.ls, synth, start.r.cutoff_hz, start.r.ls.position_quantum * start.r.cutoff_hz, 10**9
    )
    ours = start.r.ev.gap(start.r.true, (pr,))

    assert ours == pytest.approx(independent, rel=0.10)
