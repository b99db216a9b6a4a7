"""Model-discrepancy workflow: on logs from our simulator with one hidden effect (random seeded
parameters) it names the effect and at least halves the held-out gap; with none it says none."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import InputError
from planner.ident import read_dataset
from planner.ident.discrepancy import diagnose_dataset, split_runs
from planner.ident.example import make_example_dataset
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


@pytest.fixture(scope="module")
def nominal() -> JointParams:
    return JointParams.from_arm(load_arm("trailer_arm"), "forearm")


@pytest.mark.parametrize(
    ("effect", "seed"),
    [
        ("stribeck", 101),
        ("backlash", 103),
        ("armature_inductance", 104),
        ("gravity", 105),
        ("joint_compliance", 106),
    ],
)
def test_hidden_effect_is_named_and_gap_halved(
    tmp_path: Path, nominal: JointParams, effect: str, seed: int
) -> None:
    made = make_example_dataset(tmp_path / effect, "forearm", effect, seed=seed, **SHORT)
    res = diagnose_dataset(read_dataset(made.path), nominal)
    assert res.missing_effect == effect, [(c.name, c.score) for c in res.candidates]
    assert res.gap_after <= 0.5 * res.gap_before
    key = MAIN_PARAMETER[effect]
    fitted = res.corrected.effects[effect][key]
    assert fitted == pytest.approx(made.effect_parameters[key], rel=0.35)


def test_position_ripple_through_the_cli(tmp_path: Path) -> None:
    made = make_example_dataset(
        tmp_path / "ripple", "forearm", "position_ripple", seed=102, **SHORT
    )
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
    ):
        assert key in doc
    assert doc["missing_effect"] == "position_ripple"
    assert doc["gap_after"] <= 0.5 * doc["gap_before"]
    true = made.effect_parameters
    fitted = doc["parameters"]["effect"]["position_ripple"]
    assert fitted["cycles_per_rev"] == true["cycles_per_rev"]  # found from the data
    assert fitted["amplitude_Nm"] == pytest.approx(true["amplitude_Nm"], rel=0.35)
    assert {c["name"] for c in doc["candidates"]} == set(MAIN_PARAMETER)
    assert png.stat().st_size > 10_000
    # the corrected model loads and carries the effect; it is never overwritten
    arm = load_arm(model)
    forearm = arm.joint("forearm")
    assert forearm.effects["position_ripple"]["cycles_per_rev"].v == true["cycles_per_rev"]
    assert forearm.friction.coulomb_pos_Nm.source.startswith("fitted by planner discrepancy")
    again = CliRunner().invoke(app, [*args, "--write-model", str(model)])
    assert again.exit_code == 2 and "exists" in again.output


def test_no_hidden_effect_gives_none(tmp_path: Path, nominal: JointParams) -> None:
    made = make_example_dataset(tmp_path / "none", "forearm", None, seed=107, **SHORT)
    res = diagnose_dataset(read_dataset(made.path), nominal)
    assert res.missing_effect == "none", [(c.name, c.held_out_gap, c.score) for c in res.candidates]
    assert res.gap_after == res.gap_before
    assert len(res.candidates) == 6 and res.corrected.effects == {}


def test_split_keeps_a_third_out_by_content(tmp_path: Path) -> None:
    made = make_example_dataset(
        tmp_path / "s", "forearm", None, seed=1, step_run_s=0.5, long_run_s=0.6
    )
    ds = read_dataset(made.path)
    fit, held = split_runs(ds.runs)
    assert len(held) == len(ds.runs) // 3 and not {r.name for r in fit} & {r.name for r in held}
    renamed = tuple(
        r.__class__(f"x{k}.csv", r.path, r.time_s, r.voltage_V, r.motor_angle_rad)
        for k, r in enumerate(ds.runs)
    )
    _, held2 = split_runs(renamed)
    # same runs held out whatever the files are called
    assert [r.voltage_V.sum() for r in held] == [r.voltage_V.sum() for r in held2]


def test_bad_input(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["discrepancy", str(tmp_path / "nothing"), "--json", "o.json"])
    assert result.exit_code == 2 and "nothing" in result.output
    made = make_example_dataset(
        tmp_path / "s", "forearm", None, seed=1, step_run_s=0.5, long_run_s=0.6
    )
    with pytest.raises(InputError, match="unknown candidate"):
        diagnose_dataset(read_dataset(made.path), None, candidates=("friction_magic",))


@pytest.mark.parametrize("name", ["forearm_example", "upper_arm_example"])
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
