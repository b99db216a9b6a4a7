"""Compliance on voltage drives: the ringing screen, the spring solved from the observed pole,
and the diagnosis of a held-out compliant joint (issue 12).

The held-out sets come from the independent simulator in ``tests/heldout`` (not
:mod:`planner.ident.plant`); the true observed pole is computed here from the truth file's
two-body parameters, not by the code under test.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from heldout.cases import CASE_TABLE, draw_cases
from heldout.generate import write_case

from planner.ident.description import load_logset
from planner.ident.models import _spring_of_pole, ringing_screen
from planner.ident.verdict import diagnose_logset

COMPLIANCE_VOLTAGE = 15  # upper arm, voltage drive, open loop
SEED = 3141
"""A development seed on which main bc69565 named this case `backlash` (ratio 0.48): the
compliance fit ended overdamped at 5.9 Hz, ζ 2, so the test fails there."""


def _case(index: int, out: Path, seed: int = SEED) -> tuple[Path, dict[str, object]]:
    (case,) = draw_cases(seed, [index])
    write_case(case, out, seed)
    truth = json.loads((out / "truth" / f"{case.name}.json").read_text(encoding="utf-8"))
    return out / "sets" / case.name / "description.yaml", truth


def _observed_pole(
    jm: float, jl: float, k: float, c: float, bm: float, bl: float
) -> tuple[float, float]:
    """(frequency Hz, damping ratio) of the oscillating root of the two-body system, from the
    equations of motion's state matrix (independent of the polynomial the code inverts)."""
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-k / jm, -(c + bm) / jm, k / jm, c / jm],
            [0.0, 0.0, 0.0, 1.0],
            [k / jl, c / jl, -k / jl, -(c + bl) / jl],
        ]
    )
    ev = np.linalg.eigvals(a)
    s = ev[np.argmax(np.abs(ev.imag))]
    return float(abs(s) / (2.0 * math.pi)), float(-s.real / abs(s))


def test_case_index_is_compliance_on_a_voltage_drive() -> None:
    assert CASE_TABLE[COMPLIANCE_VOLTAGE][:2] == ("joint_compliance", "upper_arm")


@pytest.mark.parametrize(
    ("jm", "jl", "k", "c", "bm", "bl"),
    [
        (2.7, 14.5, 7191.0, 23.4, 660.0, 1.0),  # a back-EMF-held motor: the load swings
        (0.5, 2.0, 3.0e4, 5.0, 0.0, 0.0),  # a force drive, lightly damped
        (1.0, 1.0, 1.0e3, 40.0, 10.0, 5.0),
    ],
)
def test_spring_of_pole_inverts_the_two_body_pole(
    jm: float, jl: float, k: float, c: float, bm: float, bl: float
) -> None:
    f, zeta = _observed_pole(jm, jl, k, c, bm, bl)
    found = _spring_of_pole(f, zeta, jm, jl, bm, bl)
    assert found is not None
    assert found[0] == pytest.approx(k, rel=1e-6)
    assert found[1] == pytest.approx(c, rel=1e-6, abs=1e-9 * k)


def _truth_pole(truth: dict[str, object]) -> tuple[float, float]:
    pl = truth["plant"]
    assert isinstance(pl, dict)
    bm = pl["Km_Nm_per_A"] * pl["Kb_V_s_per_rad"] / pl["Ra_ohm"]
    bm += pl["friction_motor"]["viscous_pos_Nm_s_per_rad"]
    bl = pl["friction_load"]["viscous_pos_Nm_s_per_rad"]
    return _observed_pole(
        pl["J_motor_kg_m2"],
        pl["J_load_kg_m2"],
        pl["stiffness_Nm_per_rad"],
        pl["damping_Nm_s_per_rad"],
        bm,
        bl,
    )


def test_ringing_screen_finds_the_observed_pole_of_a_heldout_compliant_joint(
    tmp_path: Path,
) -> None:
    desc, truth = _case(COMPLIANCE_VOLTAGE, tmp_path)
    f_true, zeta_true = _truth_pole(truth)
    # the spring's own resonance is far above what the motor's encoder sees ring
    ep = truth["effect_params"]
    assert isinstance(ep, dict)
    assert ep["natural_hz"] > 2.0 * f_true
    ls = load_logset(desc)
    found = ringing_screen([(r.position, r.force) for r in ls.runs], ls.runs[0].dt_s, 0.005)
    assert found, "no ringing found"
    f, zeta = found[0]
    assert f == pytest.approx(f_true, rel=0.15)
    assert zeta == pytest.approx(zeta_true, rel=0.5)


def test_compliance_on_a_voltage_drive_is_named_and_halves_the_gap(tmp_path: Path) -> None:
    desc, truth = _case(COMPLIANCE_VOLTAGE, tmp_path)
    v = diagnose_logset(load_logset(desc), candidates=("compliance", "backlash"))
    assert v.verdict == "compliance", [(c.name, c.score, c.test_gap) for c in v.candidates]
    assert v.gap_after <= 0.5 * v.gap_before
    pars = {c.name: c.parameters for c in v.candidates}["compliance"]
    ep = truth["effect_params"]
    assert isinstance(ep, dict)
    assert pars["frequency_hz"] == pytest.approx(ep["natural_hz"], rel=0.35)
