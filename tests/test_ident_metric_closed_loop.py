"""The closed-loop force metric under stiction, against the independent simulator (issue 12,
session 7).

On held-out 101/04 (Stribeck friction, current drive, closed loop) the true parameters scored
7.3 N on the reference-step run, against 2.3 N for a fit without the effect, and that run
decides the pooled gap: a model without the Stribeck dip scored only 1.5x the true one. The
cause is measured, and it is not where the joint stops: our kernel's semi-implicit position
update runs v·h/2 ahead after each speed-up, and in a saturated step the controller's output
falls from +limit to −limit within a few samples, so a lead of a few counts puts the output's
switch tens of N off (the true model's step run: 7.3 N at the evaluator's 4 substeps, 2.2 N at
16, 1.5 N with the position advanced by the mean of each substep's two speeds). Restarting the
loop in the metric (every 0.1 s, or where the joint comes to rest) was measured too and left
out: both made 101/04 worse (ratio 0.511 and 0.537 against 0.437), see the xfail reason.

The held-out set comes from the independent simulator in ``tests/heldout`` (not
:mod:`planner.ident.plant`), on development seed 101.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from heldout.cases import CASE_TABLE, draw_cases
from heldout.generate import write_case

from planner.ident.description import LogSet, load_logset
from planner.ident.evaluation import _Evaluator, _loop, _prepare
from planner.ident.idim import idim
from planner.ident.noise_floor import noise_floor
from planner.ident.plant import PlantParams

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


@pytest.mark.xfail(
    strict=True,
    reason=(
        "the kernel's semi-implicit position update runs v·h/2 ahead after each speed-up: in "
        "the saturated steps the true plant's output switch lands tens of N off (its step run "
        "7.3 N, the floor's rig at 16x substeps 2.7 N pooled); measured passing with the rigid "
        "body's position advanced by the mean of the substep's speeds (commit d954a27, "
        "reverted: the floor's rig test and the fits on 101/04 then need rework): true "
        "0.85 N, floor 0.93 N, wrong friction 2.62 N"
    ),
)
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
    # measured at 5d454a3: true 2.86 N, floor 2.71 N, the wrong friction 4.20 N (1.5x): the
    # step run decides the pooled gap for every model (see the xfail reason)
    assert gap_true <= 1.25 * nf.floor
    assert gap_wrong >= 2.0 * gap_true
    assert gap_wrong > nf.bound
