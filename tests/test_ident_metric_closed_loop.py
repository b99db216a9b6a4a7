"""The closed-loop gap metric restarted from the measured state (issue 12, metric5).

Under stiction a closed loop run whole from the reference carries every difference in where
the joint stopped to the end of the run, and a saturated step's stop is chaotic: the true
parameters scored 7.3 N on held-out 101/04's step run, against 2.3 N for a fit without the
effect. :meth:`planner.ident.evaluation._Evaluator.error` now restarts the loop where the
measured joint comes to rest, the controller's integral carried by the excitation.

The held-out set comes from the independent simulator in ``tests/heldout`` (not
:mod:`planner.ident.plant`), on development seed 101, where the whole-run metric let the true
parameters score only 1.5x better than a model without the Stribeck dip.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from heldout.cases import CASE_TABLE, draw_cases
from heldout.generate import write_case

from planner.ident.description import LogSet, load_logset
from planner.ident.evaluation import _Evaluator, _loop, _prepare
from planner.ident.idim import idim
from planner.ident.noise_floor import noise_floor
from planner.ident.plant import PlantParams, simulate_plant

STRIBECK_CL = 4  # upper arm, current drive, closed loop, Stribeck friction
SEED = 101
"""A development seed on which the whole-run force metric scored the true parameters 2.86 N and
a model without the dip 4.20 N (1.5x), the true model's step run at 7.3 N."""


def _stribeck_set(out: Path) -> tuple[LogSet, PlantParams]:
    (case,) = draw_cases(SEED, [STRIBECK_CL])
    write_case(case, out, SEED)
    truth = json.loads((out / "truth" / f"{case.name}.json").read_text(encoding="utf-8"))
    ls = load_logset(out / "sets" / case.name / "description.yaml")
    # the truth file's motor-side plant at the joint (a rigid harmonic drive of ratio n)
    pl = truth["plant"]
    n = float(pl["ratio"])
    fm, fl = pl["friction_motor"], pl["friction_load"]
    assert pl["coupling"] == "rigid" and pl["input_kind"] == "current"
    coulomb = (fm["coulomb_pos_Nm"] + fl["coulomb_pos_Nm"]) * n
    excess = (fm["static_pos_Nm"] - fm["coulomb_pos_Nm"]) * n
    true = PlantParams(
        mass=(pl["J_motor_kg_m2"] + pl["J_load_kg_m2"]) * n * n,
        coulomb_pos=coulomb,
        coulomb_neg=(fm["coulomb_neg_Nm"] + fl["coulomb_neg_Nm"]) * n,
        viscous_pos=(fm["viscous_pos_Nm_s_per_rad"] + fl["viscous_pos_Nm_s_per_rad"]) * n * n,
        viscous_neg=(fm["viscous_neg_Nm_s_per_rad"] + fl["viscous_neg_Nm_s_per_rad"]) * n * n,
        stiction=coulomb + excess,
        effects={
            "stribeck": {
                "excess": excess,
                "speed": fm["stribeck_speed_rad_per_s"] / n,
                "exponent": fm["stribeck_exponent"],
            }
        },
    )
    return ls, true


def test_case_index_is_stribeck_in_closed_loop() -> None:
    assert CASE_TABLE[STRIBECK_CL][:2] == ("stribeck", "upper_arm")


def test_true_parameters_score_at_the_floor_and_wrong_friction_does_not(
    tmp_path: Path,
) -> None:
    ls, true = _stribeck_set(tmp_path)
    moving = tuple(r for r in ls.runs if np.ptp(r.position) > 10 * ls.position_quantum)
    cutoff = idim(ls, moving, "asymmetric").cutoff_hz
    resolution = ls.position_quantum * cutoff
    ev = _Evaluator(ls, _loop(ls), cutoff)
    preps = tuple(_prepare(ls, r, cutoff, resolution, 1000) for r in moving)
    # the floor with the parameters known: the true model's own logs under the measured noise
    nf = noise_floor(ls, ev, true, preps, cutoff, resolution)
    gap_true = ev.gap(true, preps)
    # the same joint without the Stribeck dip: Coulomb friction breaking away at its level
    wrong = true.replace(effects={}, stiction=true.coulomb_pos)
    gap_wrong = ev.gap(wrong, preps)
    # measured: 1.13 N against a floor of 1.12 N, the wrong friction 2.79 N (2.5x); whole runs
    # gave 2.86 N against 4.20 N (1.5x), the floor itself at 2.71 N from the chaotic stops
    assert gap_true <= 1.25 * nf.floor
    assert gap_wrong >= 2.0 * gap_true
    assert gap_wrong > nf.bound


def test_a_restart_changes_no_output_of_a_loop_that_the_model_explains(tmp_path: Path) -> None:
    """Logs our own kernel made with a PID loop (an integral, a two-sample speed estimate)
    and an exact encoder: restarted at each rest, the same model must give the logged output
    back, or the controller's history was carried wrong."""
    ls, true = _stribeck_set(tmp_path)
    assert ls.controller is not None
    ls = dataclasses.replace(ls, controller=ls.controller.model_copy(update={"ki": 2.0}))
    loop = _loop(ls)
    assert loop is not None and loop.ki > 0 and loop.two_sample_average and loop.cascade
    run = next(r for r in ls.runs if r.reference is not None and np.ptp(r.reference) > 0)
    assert run.reference is not None
    sim = simulate_plant(
        true, run.dt_s, reference=run.reference, loop=loop, q0=float(run.position[0])
    )
    u = sim.force_cmd / ls.input_gain
    made = dataclasses.replace(run, position=sim.position, input_raw=u, force=sim.force_cmd)
    ls = dataclasses.replace(ls, runs=(made,))
    cutoff = idim(ls, ls.runs, "asymmetric").cutoff_hz
    ev = _Evaluator(ls, loop, cutoff)
    pr = _prepare(ls, made, cutoff, ls.position_quantum * cutoff, 1000)
    assert len(ev._restarts(pr)) >= 4  # a step run: at rest between its steps
    scale = float(np.sqrt(np.mean(sim.force_cmd**2)))
    assert ev.gap(true, (pr,)) <= 1e-6 * scale
    # the bookkeeping matters: without the integral carried over, the same model is far off
    ki_lost = dataclasses.replace(loop, ki=0.0)
    assert ev.gap(true, (pr,)) < 0.1 * _Evaluator(ls, ki_lost, cutoff).gap(true, (pr,))
