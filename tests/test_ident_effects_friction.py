"""Friction effects of the described-log identification: Stribeck's shape, the inverse-model
starts of effects linear in their parameters, and telling a speed-dependent viscous term from
a Stribeck dip (issue 12).

The held-out sets come from the independent simulator in ``tests/heldout`` (not
:mod:`planner.ident.plant`), at the CI seed of ``tests/test_heldout_discrepancy.py``.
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
from planner.ident.idim import StribeckColumn, idim
from planner.ident.plant import PlantParams, simulate_plant
from planner.ident.verdict import NoiseFloor, _named_test_ratio, diagnose_logset

SEED = 12
STRIBECK_VOLTAGE = 3  # forearm, voltage drive, open loop
SPEED_VISCOUS_CL = 7  # EMPS-like screw, force drive, closed loop
SPEED_VISCOUS_SEED = 7
"""A development seed on which main dd9e0a0 named this case `stribeck` (ratio 0.61; also on seeds
101 and 202), so the test fails there (seed 12's twin was named right before)."""


def _case(index: int, out: Path, seed: int = SEED) -> tuple[Path, dict[str, object]]:
    (case,) = draw_cases(seed, [index])
    write_case(case, out, seed)
    truth = json.loads((out / "truth" / f"{case.name}.json").read_text(encoding="utf-8"))
    return out / "sets" / case.name / "description.yaml", truth


def test_case_indices_are_the_effects_named() -> None:
    assert CASE_TABLE[STRIBECK_VOLTAGE][:2] == ("stribeck", "forearm")
    assert CASE_TABLE[SPEED_VISCOUS_CL][0] == "speed_dependent_viscous"


def _steady_speed(exponent: float | None) -> float:
    st: dict[str, float] = {"excess": 2.0, "speed": 0.5}
    if exponent is not None:
        st["exponent"] = exponent
    p = PlantParams(1.0, 1.0, 1.0, 1.0, 1.0, effects={"stribeck": st})
    run = simulate_plant(p, 1e-3, force_cmd=np.full(20000, 2.3), v0=1.5)
    return float(run.speed[-1])


def test_stribeck_exponent_sets_the_curve_and_defaults_to_the_gaussian() -> None:
    # steady state: 2.3 = 1 + v + 2·exp(−(v/0.5)^δ) (above the dip's falling branch); at v ≈ 1
    # an exponential dip (δ = 1) still holds more friction than a Gaussian one (δ = 2), so the
    # joint runs slower
    v_gauss, v_default, v_exp = _steady_speed(2.0), _steady_speed(None), _steady_speed(1.0)
    assert v_default == v_gauss
    for v, d in ((v_gauss, 2.0), (v_exp, 1.0)):
        assert 1.0 + v + 2.0 * math.exp(-((v / 0.5) ** d)) == pytest.approx(2.3, abs=1e-3)
    assert v_exp < v_gauss - 0.1


def test_idim_stribeck_column_recovers_the_dip_on_heldout_logs(tmp_path: Path) -> None:
    desc, truth = _case(STRIBECK_VOLTAGE, tmp_path)
    ls = load_logset(desc)
    n = float(truth["plant"]["ratio"])  # type: ignore[index]
    ep = truth["effect_params"]
    assert isinstance(ep, dict)
    excess = (ep["static_Nm"] - ep["coulomb_Nm"]) * n
    col = StribeckColumn(ep["stribeck_speed_rad_per_s"] / n, ep["exponent"])
    moving = tuple(r for r in ls.runs if np.ptp(r.position) > 10 * ls.position_quantum)
    plain = idim(ls, moving, "asymmetric")
    with_dip = idim(ls, moving, "asymmetric", (col,), f_dyn_hz=plain.f_dyn_hz)
    assert with_dip.get("stribeck") == pytest.approx(excess, rel=0.35)
    assert with_dip.rms_error < plain.rms_error
    # the Coulomb level is the truth's, not the mean of the dip and the floor
    coulomb = 0.5 * (with_dip.get("coulomb_pos") + with_dip.get("coulomb_neg"))
    assert coulomb == pytest.approx(ep["coulomb_Nm"] * n, rel=0.2)


def test_quadratic_viscous_friction_is_not_named_stribeck(tmp_path: Path) -> None:
    """The held-out screw with Fq·ω² friction in closed loop: a Stribeck curve refitted with
    the Coulomb and viscous terms mimics a slope change over the excited speeds, so only a
    speed-viscous fit that reaches its optimum tells them apart (it used to be `stribeck` on
    three dev seeds out of four)."""
    desc, truth = _case(SPEED_VISCOUS_CL, tmp_path, SPEED_VISCOUS_SEED)
    v = diagnose_logset(load_logset(desc), candidates=("stribeck", "speed_viscous"))
    assert v.verdict == "speed_viscous"
    assert v.gap_after <= 0.5 * v.gap_before
    (c,) = (c for c in v.candidates if c.name == "speed_viscous")
    n = float(truth["plant"]["ratio"])  # type: ignore[index]
    fq = float(truth["effect_params"]["quadratic_Nm_s2_per_rad2"]) * n**3  # type: ignore[index]
    assert c.parameters["coefficient"] == pytest.approx(fq, rel=0.35)


def _floor(log_sd: float) -> NoiseFloor:
    return NoiseFloor(1.0, 1.5, 0.95, log_sd, (1.0,) * 8, {})


def test_a_named_effect_must_remove_a_quarter_of_the_test_gap_and_more_than_the_noise() -> None:
    assert _named_test_ratio(_floor(0.0)) == pytest.approx(0.75)
    # replicates spread 30 % in log: two gaps' ratio moves by √2·0.3; 1.645 of that at 95 %
    assert _named_test_ratio(_floor(0.3)) == pytest.approx(math.exp(-1.6449 * 0.3 * 2**0.5), 1e-3)
    assert _named_test_ratio(_floor(0.3)) < 0.75
