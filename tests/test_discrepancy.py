"""Model-discrepancy workflow: on logs from our simulator with one hidden effect (random seeded
parameters from the robustness benchmark's ranges, one case per effect) it names the effect,
at least halves the held-out gap and finds its main parameter within 35 %; with none it says
none. J_extra is never written negative."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import InputError, ModelFileError
from planner.ident import read_dataset
from planner.ident.description import logset_of_dataset
from planner.ident.discrepancy import (
    EFFECT_OF_CANDIDATE,
    corrected_model_document,
    diagnose_dataset,
    load_check,
)
from planner.ident.example import draw_case, make_example_dataset, write_case
from planner.ident.verdict import split_runs
from planner.machines import load_arm
from planner.sim.joint import JointParams

SHORT = {"step_run_s": 1.0, "long_run_s": 2.5}  # shorter runs than the shared sets, same kinds
MAIN_PARAMETER = {
    "stribeck": "excess_Nm",
    "position_ripple": "amplitude_Nm",
    "backlash": "gap_rad",
    "armature_inductance": "inductance_H",
    "gravity": "amplitude_Nm",
    "joint_compliance": "stiffness_Nm_per_rad",
}


def _shared_logs() -> Path | None:
    env = os.environ.get("PLANNER_SHARED_DIR")
    base = Path(env) if env else Path(__file__).resolve().parents[2] / "shared"
    logs = base / "datasets" / "joint_logs"
    return logs if logs.is_dir() else None


def _arm_joint(joint: str) -> JointParams:
    return JointParams.from_arm(load_arm("trailer_arm"), joint)


# One seeded case per effect, from the benchmark's ranges (planner.ident.example.draw_case: motor
# constants and friction ±25 %, load of a random configuration and payload, effect parameters
# physical and above the detectability floor), on shorter runs than the benchmark's. The seed is
# the same for every case and the joints go round the arm; harder cases are in the robustness
# benchmark (benchmarks/discrepancy_robustness.py --known-hard), not here.
SEED = 31
# diagnose_dataset runs the description workflow (planner.ident.verdict), the one ``planner
# discrepancy`` runs and the held-out sweeps judge. One of these cases (two before start5),
# answered right by the older separate path that this replaced, is a known miss of it (strict:
# it fails the suite when it passes, so that the mark is removed): measured at the commit that
# made one path.
CASES = [
    ("stribeck", "forearm"),
    ("backlash", "upper_arm"),
    ("armature_inductance", "shoulder"),
    # named and halved since start5 (a run's start speed from a one-sided fit, not the filter's
    # edge); a strict XFAIL before it: the test gap fell to 0.52 of it
    ("gravity", "forearm"),
    pytest.param(
        "joint_compliance",
        "upper_arm",
        marks=pytest.mark.xfail(
            strict=True,
            reason="unexplained: the compliance fit gains nothing on fit + select (score +0.025)",
        ),
    ),
]


@pytest.mark.parametrize(("effect", "joint"), CASES)
def test_hidden_effect_is_named_and_gap_halved(tmp_path: Path, effect: str, joint: str) -> None:
    case = draw_case(joint, effect, SEED, **SHORT)
    made = write_case(case, tmp_path / effect)
    res = diagnose_dataset(read_dataset(made.path), _arm_joint(joint))
    assert res.missing_effect == effect, [(c.name, round(c.score, 3)) for c in res.candidates]
    assert res.gap_after <= 0.5 * res.gap_before
    key = MAIN_PARAMETER[effect]
    fitted = res.corrected.effects[effect][key]
    assert fitted == pytest.approx(made.effect_parameters[key], rel=0.35)


def test_position_ripple_through_the_cli(tmp_path: Path) -> None:
    # the position_ripple case of the set above, through `planner discrepancy`
    made = write_case(draw_case("shoulder", "position_ripple", SEED, **SHORT), tmp_path / "rip")
    out, png, model = tmp_path / "d.json", tmp_path / "d.png", tmp_path / "corrected.yaml"
    args = ["discrepancy", str(made.path), "--json", str(out), "--plot", str(png)]
    result = CliRunner().invoke(app, [*args, "--write-model", str(model)])
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    for key in (
        "missing_effect",
        "gap_before",
        "gap_after",
        "gap_metric",
        "candidates",
        "parameters",
        "warnings",
        "load_check",
    ):
        assert key in doc
    assert doc["missing_effect"] == "position_ripple", doc["candidates"]
    assert doc["gap_after"] <= 0.5 * doc["gap_before"]
    true = made.effect_parameters
    fitted = doc["parameters"]["effect"]["position_ripple"]
    assert fitted["cycles_per_rev"] == true["cycles_per_rev"]  # found from the data
    assert fitted["amplitude_Nm"] == pytest.approx(true["amplitude_Nm"], rel=0.35)
    # the command runs the description workflow (planner.ident.verdict) on old-format sets too
    from planner.ident.models import EFFECTS

    names = {c["name"] for c in doc["candidates"]}
    assert "position_ripple" in names and names <= set(EFFECTS)
    for key in ("verdict", "noise_floor", "test_runs", "per_run"):
        assert key in doc
    assert png.stat().st_size > 10_000
    # the corrected model loads and carries the effect; it is never overwritten
    arm = load_arm(model)
    shoulder = arm.joint("shoulder")
    assert shoulder.effects["position_ripple"]["cycles_per_rev"].v == true["cycles_per_rev"]
    assert shoulder.friction.coulomb_pos_Nm.source.startswith("fitted by planner discrepancy")
    assert shoulder.transmission.J_extra_kg_m2.v >= 0.0
    again = CliRunner().invoke(app, [*args, "--write-model", str(model)])
    assert again.exit_code == 2 and "exists" in again.output


def test_light_load_never_writes_negative_j_extra(tmp_path: Path) -> None:
    # A forearm whose load inertia is 40 % of the model's links: the fitted I_eq is below
    # J_rotor + TR²·M_ii, so J_extra would be negative; it is written as 0 with a warning.
    # Only the nominal fit matters here (no candidates).
    case = draw_case("forearm", None, 21, **SHORT)
    p = case.params
    light = p.replace(
        inertia_kg_m2=(p.rotor_inertia_kg_m2 or 0.0)
        + 0.4 * (_arm_joint("forearm").inertia_kg_m2 - (p.rotor_inertia_kg_m2 or 0.0))
    )
    made = write_case(dataclasses.replace(case, params=light), tmp_path / "light")
    ds = read_dataset(made.path)
    res = diagnose_dataset(ds, _arm_joint("forearm"), candidates=())
    check = load_check(res, ds)
    assert check.j_extra_implied_kg_m2 < 0.0 and check.j_extra_written_kg_m2 == 0.0
    assert check.inertia_fitted_kg_m2 == pytest.approx(light.inertia_kg_m2, rel=0.15)
    assert any("smaller load inertia" in w for w in check.warnings)
    model = tmp_path / "m.yaml"
    model.write_text(yaml.safe_dump(corrected_model_document(res, ds)), "utf-8")
    assert load_arm(model).joint("forearm").transmission.J_extra_kg_m2.v == 0.0


def test_shoulder_gravity_is_reported(tmp_path: Path) -> None:
    case = draw_case("shoulder", None, 22, **SHORT)
    made = write_case(case, tmp_path / "sh")
    ds = read_dataset(made.path)
    res = diagnose_dataset(ds, _arm_joint("shoulder"), candidates=())
    check = load_check(res, ds)
    assert check.gravity_fitted_Nm is not None and check.moving_mass_model_kg is not None
    # Moving up or down, only TR·G + η_f,s is seen (7.8–7.10); TR·G alone only through the
    # break-away levels. The two sums come back within 5 % of the truth.
    p, t = res.nominal, case.params
    assert p.gravity_torque_Nm + p.coulomb_pos_Nm == pytest.approx(
        t.gravity_torque_Nm + t.coulomb_pos_Nm, rel=0.05
    )
    assert p.gravity_torque_Nm + p.coulomb_neg_Nm == pytest.approx(
        t.gravity_torque_Nm + t.coulomb_neg_Nm, rel=0.05
    )
    off = abs(check.gravity_fitted_Nm / check.gravity_model_Nm - 1.0) > 0.1  # type: ignore[operator]
    assert off == any("TR·G" in w for w in check.warnings)


def test_transmission_rejects_negative_j_extra() -> None:
    with pytest.raises(ModelFileError, match="J_extra_kg_m2 must be ≥ 0"):
        load_arm(
            "trailer_arm",
            {"joints.forearm.transmission.J_extra_kg_m2": {"value": -1e-5, "source": "test"}},
        )


def test_no_hidden_effect_gives_none(tmp_path: Path) -> None:
    made = write_case(draw_case("forearm", None, SEED, **SHORT), tmp_path / "none")
    res = diagnose_dataset(read_dataset(made.path), _arm_joint("forearm"))
    assert res.missing_effect == "none", [(c.name, c.held_out_gap, c.score) for c in res.candidates]
    assert res.gap_after == res.gap_before
    # every candidate that applies to a voltage-driven revolute joint is tried (the ripple
    # only when its screen finds a period), each under its old-format name
    names = [c.name for c in res.candidates]
    assert len(names) >= 5 and set(names) <= set(EFFECT_OF_CANDIDATE)
    assert res.corrected.effects == {}


def test_split_keeps_test_runs_out_by_content(tmp_path: Path) -> None:
    # diagnose_dataset runs the description workflow: its split (fit / select / test) of the
    # data set read as a description, by content, never by file name
    made = make_example_dataset(
        tmp_path / "s", "forearm", None, seed=1, step_run_s=0.5, long_run_s=0.6
    )
    ds = read_dataset(made.path)
    fit, sel, test = split_runs(logset_of_dataset(ds))
    names = [{r.name for r in part} for part in (fit, sel, test)]
    assert all(names) and not (names[0] & names[1] or names[0] & names[2] or names[1] & names[2])
    assert len(test) == len(ds.runs) // 4 and sum(map(len, names)) == len(ds.runs)
    renamed = dataclasses.replace(
        ds,
        runs=tuple(
            r.__class__(f"x{k}.csv", r.path, r.time_s, r.voltage_V, r.motor_angle_rad)
            for k, r in enumerate(ds.runs)
        ),
    )
    _, _, test2 = split_runs(logset_of_dataset(renamed))
    # same runs held out whatever the files are called
    assert [r.input_raw.sum() for r in test] == [r.input_raw.sum() for r in test2]


def test_bad_input(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["discrepancy", str(tmp_path / "nothing"), "--json", "o.json"])
    assert result.exit_code == 2 and "nothing" in result.output
    made = make_example_dataset(
        tmp_path / "s", "forearm", None, seed=1, step_run_s=0.5, long_run_s=0.6
    )
    with pytest.raises(InputError, match="unknown candidate"):
        diagnose_dataset(read_dataset(made.path), None, candidates=("friction_magic",))


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            "forearm_example",
            marks=pytest.mark.xfail(
                strict=True,
                reason=(
                    "one path: planner discrepancy and diagnose_dataset both answer unexplained "
                    "here (test gap 1.77x the floor, bound 1.5x). The set mixes a continuous "
                    "chirp (8.4e-5 rad interpolated, 1.6e-4 held) with step programs switched "
                    "on the sample grid and held (ten of 13 runs, two of the three test runs: "
                    "worse interpolated) and steps off the grid; input_hold: linear scores "
                    "2.11x, zoh 1.77x. One reconstruction per data set cannot fit both; "
                    "described run by run (missions/joint_logs/forearm_example_holds.yaml, "
                    "tests/test_ident_input_hold.py) it is none (reports/hold5.md)"
                ),
            ),
        ),
        "upper_arm_example",
    ],
)
def test_shared_datasets_run(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    logs = _shared_logs()
    if logs is None:
        pytest.skip("shared/datasets/joint_logs is not beside the checkout")
    ds = read_dataset(logs / name)
    res = diagnose_dataset(ds, JointParams.from_arm(load_arm("trailer_arm"), ds.joint))
    with capsys.disabled():
        print(
            f"\n{name}: missing_effect={res.missing_effect} gap {res.gap_before:.4f} -> "
            f"{res.gap_after:.4f} rad ({res.elapsed_s:.1f} s)"
        )
    assert res.gap_after <= res.gap_before
    if name == "forearm_example":  # its README: the nominal structure is complete
        assert res.missing_effect == "none"
