"""The noise floor's synthetic rig against an independent rig (floor5, issue 12).

A closed-loop run that starts at rest, simulated by the held-out simulator (tests/heldout/sim.py:
RK4 at 0.1 ms, its own sampled controller) with the true plant and no noise, is scored by our
evaluator with the true parameters. The floor's synthetic rig (planner/ident/noise_floor.py),
given the same true parameters and the log, must score within 5 % of that: it stands for a
continuous rig. At the 4× substeps it had before floor5 it scored less (the evaluator's own
discretisation error against a finer rig, first order in the step, hidden by the 1.5× margin).
"""

from __future__ import annotations

import numpy as np
import pytest
from heldout_truth import CleanRun, clean_run

from planner.ident.evaluation import _prepare
from planner.ident.noise_floor import _RIG_SUBSTEPS, _synthetic

SEED = 8080  # a development seed: its case 1 is where verdict4 measured the floor's bias
CASE = 1  # none, EMPS-like force drive, closed loop


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> CleanRun:
    return clean_run(
        tmp_path_factory.mktemp("heldout_floor"),
        SEED,
        CASE,
        lambda r: r.record_from == 0 and r.kind == "sine",
    )


def _rig_gap(r: CleanRun, rig_substeps: int) -> float:
    synth = _synthetic(
        r.ls, r.ev, r.true, r.clean, np.random.default_rng(3), 0.0, 0.0, rig_substeps
    )
    pr = _prepare(r.ls, synth, r.cutoff_hz, r.ls.position_quantum * r.cutoff_hz, 10**9)
    return r.ev.gap(r.true, (pr,))


def test_the_rig_scores_what_an_independent_rig_scores(rig: CleanRun) -> None:
    """A run that starts at rest (no start-speed estimate involved): the rig at
    :data:`_RIG_SUBSTEPS` scores within 5 % of the independent rig; at 4× (before floor5) it
    scored less by more than 5 % (the kernel's discretisation error, first order in the step)."""
    independent = rig.ev.gap(rig.true, (rig.clean,))
    assert _rig_gap(rig, _RIG_SUBSTEPS) == pytest.approx(independent, rel=0.05)
    assert _rig_gap(rig, 4) < 0.95 * independent
