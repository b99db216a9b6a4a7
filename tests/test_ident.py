"""Chapter-7 identification: Table 7.1 back from our simulator's logs; the shared data sets; bad
input answered with the file at fault and exit code 2."""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import DatasetError
from planner.ident import identify_chapter7, read_dataset
from planner.ident.chapter7 import OZ_IN_PER_NM
from planner.ident.example import make_example_dataset

TABLE_7_1 = {  # oz-in and oz-in·s/rad at the motor shaft
    "shoulder": (119.9266, -119.9266, 1.39339, 1.25032, 119.9266, 171.1379),
    "upper_arm": (33.5834, -39.5694, 0.01148, 0.10179, 36.5764, None),
    "forearm": (73.8532, -73.0379, 0.36471, 0.47155, 73.4455, None),
}


def shared_dir() -> Path | None:
    env = os.environ.get("PLANNER_SHARED_DIR")
    base = Path(env) if env else Path(__file__).resolve().parents[2] / "shared"
    logs = base / "datasets" / "joint_logs"
    return logs if logs.is_dir() else None


@pytest.fixture(scope="module")
def shared_logs() -> Path:
    path = shared_dir()
    if path is None:
        pytest.skip("shared/datasets/joint_logs is not beside the checkout")
    return path


@pytest.fixture(scope="module")
def good_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("logs") / "forearm"
    make_example_dataset(out, "forearm", seed=5, step_run_s=1.2, long_run_s=1.0)
    return out


@pytest.mark.parametrize("joint", ["shoulder", "upper_arm", "forearm"])
def test_table_7_1_comes_back(tmp_path: Path, joint: str) -> None:
    # Voltage noise 5 mV: the upper arm's + viscous term is 0.1 % of its back-EMF damping, so
    # 10 % of it needs each step's plateau voltage known to about 0.2 mV (mean of ~900 samples).
    make_example_dataset(
        tmp_path / joint, joint, seed=2, perturb=False, voltage_noise_V=0.005, long_run_s=1.0
    )
    res = identify_chapter7(read_dataset(tmp_path / joint))
    c_pos, c_neg, v_pos, v_neg, stiction, gravity = TABLE_7_1[joint]
    assert res.coulomb_pos_Nm * OZ_IN_PER_NM == pytest.approx(c_pos, rel=0.02)
    assert res.coulomb_neg_Nm * OZ_IN_PER_NM == pytest.approx(c_neg, rel=0.02)
    assert res.stiction_Nm * OZ_IN_PER_NM == pytest.approx(stiction, rel=0.02)
    assert res.viscous_pos_Nm_s_per_rad * OZ_IN_PER_NM == pytest.approx(v_pos, rel=0.10)
    assert res.viscous_neg_Nm_s_per_rad * OZ_IN_PER_NM == pytest.approx(v_neg, rel=0.10)
    if gravity is None:
        assert res.gravity_torque_Nm is None
    else:
        assert res.gravity_torque_Nm is not None
        assert res.gravity_torque_Nm * OZ_IN_PER_NM == pytest.approx(gravity, rel=0.02)


@pytest.mark.parametrize("name", ["forearm_example", "upper_arm_example"])
def test_shared_datasets_are_identified(shared_logs: Path, name: str, tmp_path: Path) -> None:
    ds = read_dataset(shared_logs / name)
    assert len(ds.runs) >= 10
    res = identify_chapter7(ds)
    assert res.coulomb_pos_Nm > 0.0 > res.coulomb_neg_Nm
    assert res.gravity_torque_Nm is None  # horizontal joints
    out = tmp_path / "id.json"
    result = CliRunner().invoke(app, ["identify", str(shared_logs / name), "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert '"coulomb_neg_Nm"' in out.read_text()


def test_identify_cli_json_keys(good_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "t.json"
    result = CliRunner().invoke(app, ["identify", str(good_dataset), "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "Coulomb friction" in result.output
    import json

    doc = json.loads(out.read_text())
    for key in (
        "coulomb_pos_Nm",
        "coulomb_neg_Nm",
        "viscous_pos_Nm_s_per_rad",
        "viscous_neg_Nm_s_per_rad",
        "stiction_Nm",
        "gravity_torque_Nm",
    ):
        assert key in doc
    assert doc["gravity_torque_Nm"] is None and doc["coulomb_neg_Nm"] < 0


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _edit_csv(path: Path, fn: object) -> None:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")  # type: ignore[operator]


def _swap_rows(lines: list[str]) -> list[str]:
    return [*lines[:10], lines[11], lines[10], *lines[12:]]


def _freeze(lines: list[str]) -> list[str]:
    return [lines[0]] + [",".join([*row.split(",")[:2], "1.0"]) for row in lines[1:]]


BREAKERS = {
    "missing manifest": (lambda d: (d / "dataset.yaml").unlink(), "dataset.yaml", "missing file"),
    "missing run file": (lambda d: (d / "chirp.csv").unlink(), "chirp.csv", "missing file"),
    "unknown column": (
        lambda d: _edit_csv(d / "triangle.csv", lambda ls: ["time_s,voltage_V,angle_deg", *ls[1:]]),
        "triangle.csv",
        "unknown columns",
    ),
    "non-monotonic time": (
        lambda d: _edit_csv(d / "step_p050.csv", _swap_rows),
        "step_p050.csv",
        "not strictly increasing",
    ),
    "no motion": (
        lambda d: _edit_csv(d / "step_n035.csv", _freeze),
        "step_n035.csv",
        "no motion",
    ),
    "missing motor constants": (
        lambda d: (d / "dataset.yaml").write_text(
            (d / "dataset.yaml").read_text().replace("  Kb_V_s_per_rad:", "  Kb_typo:")
        ),
        "dataset.yaml",
        "missing motor constants: Kb_V_s_per_rad",
    ),
}


@pytest.mark.parametrize("case", sorted(BREAKERS))
def test_malformed_datasets_name_the_file(good_dataset: Path, tmp_path: Path, case: str) -> None:
    breaker, file, words = BREAKERS[case]
    bad = _copy(good_dataset, tmp_path / "bad")
    breaker(bad)
    with pytest.raises(DatasetError, match=words) as info:
        read_dataset(bad)
    assert file in info.value.file
    result = CliRunner().invoke(app, ["identify", str(bad)])
    assert result.exit_code == 2
    assert file in result.output and "Traceback" not in result.output


def test_too_few_moving_steps(good_dataset: Path, tmp_path: Path) -> None:
    bad = _copy(good_dataset, tmp_path / "few")
    text = (bad / "dataset.yaml").read_text()
    for name in ("step_n035.csv", "step_n050.csv", "step_n075.csv", "step_n100.csv"):
        text = text.replace(f"- {name}\n", "")
    (bad / "dataset.yaml").write_text(text)
    with pytest.raises(DatasetError, match="too few moving steps"):
        identify_chapter7(read_dataset(bad))
    # the command still answers: the inverse-dynamics fit needs no plateaus
    result = CliRunner().invoke(app, ["identify", str(bad)])
    assert result.exit_code == 0, result.output
    assert "chapter-7 table not available" in result.output and "IDIM" in result.output


def test_two_levels_in_one_run_are_two_plateaus(good_dataset: Path, tmp_path: Path) -> None:
    # a run holding two torque levels (up, then higher) once crashed find_step (IndexError)
    from planner.ident.chapter7 import find_plateaus

    ds = read_dataset(good_dataset)
    run = next(r for r in ds.runs if r.name == "step_p050.csv")
    v = run.voltage_V.copy()
    on = np.flatnonzero(np.abs(v) > 0.5 * np.max(np.abs(v)))
    v[on[len(on) // 2] :] = np.where(
        np.abs(v[on[len(on) // 2] :]) > 0.5 * np.max(np.abs(v)),
        1.5 * v[on[0]],
        v[on[len(on) // 2] :],
    )
    plateaus = find_plateaus(run.__class__(run.name, run.path, run.time_s, v, run.motor_angle_rad))
    assert len(plateaus) == 2
    assert plateaus[0][3] and not plateaus[1][3]  # the first from rest, the second not
    assert plateaus[1][2] == pytest.approx(1.5 * plateaus[0][2], rel=0.02)


def test_bundled_demo_dataset_identifies() -> None:
    from planner.cli.ident_cmd import demo_dataset_dir, demo_identification

    buf = io.StringIO()
    res = demo_identification(Console(file=buf, width=120))
    # made from table 7.1 perturbed by at most ±10 %: the table must land there
    assert 0.85 * 73.85 < res.coulomb_pos_Nm * OZ_IN_PER_NM < 1.15 * 73.85
    assert "Stiction" in buf.getvalue()
    assert np.isfinite(res.inertia_kg_m2)
    result = CliRunner().invoke(app, ["identify", str(demo_dataset_dir())])
    assert result.exit_code == 0 and "Stiction" in result.output
