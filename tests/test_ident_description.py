"""Dataset descriptions and IDIM: user-named columns and units, CSV and MAT, relative paths,
errors naming the file and the field; IDIM recovers a joint simulated here (a plain Euler loop
written in this file, not the project's plant) with a current drive, a motor encoder in counts,
a recording that starts mid-motion and a run that never moves; and the shared EMPS benchmark
against its published values."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io
import yaml
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import DatasetError
from planner.ident.description import SCHEMA_PATH, load_logset, schema_document
from planner.ident.idim import idim

# a prismatic ball-screw axis, joint side
TRUE = {"mass": 12.0, "fc_pos": 8.0, "fc_neg": 6.0, "fv_pos": 40.0, "fv_neg": 55.0}
KT = 0.05  # N·m/A
LEAD = 0.005  # m/rev
COUNTS = 2000  # per motor rev
DT = 0.002


def _simulate(
    force: np.ndarray, v0: float = 0.0, fs: float = 9.0, limit_N: float | None = None
) -> np.ndarray:
    """M·a = F − Fc,s − Fv,s·v with stiction fs; 10 explicit substeps per sample. With
    ``limit_N`` the drive delivers the commanded force clipped at ±limit_N (a hidden effect)."""
    m, h = TRUE["mass"], DT / 10
    q, v = 0.0, v0
    out = np.empty(force.size)
    if limit_N is not None:
        force = np.clip(force, -limit_N, limit_N)
    for k, f in enumerate(force):
        out[k] = q
        for _ in range(10):
            if v == 0.0 and abs(f) <= fs:
                continue
            s = math.copysign(1.0, v if v != 0.0 else f)
            fr = (
                (TRUE["fc_pos"] + TRUE["fv_pos"] * v)
                if s > 0
                else (-TRUE["fc_neg"] + TRUE["fv_neg"] * v)
            )
            v_new = v + h * (f - fr) / m
            v = 0.0 if v_new * s < 0 else v_new
            q += h * v
    return out


def _write_set(folder: Path, mat: bool = False, limit_N: float | None = None) -> Path:
    rng = np.random.default_rng(3)
    n_tr = 2 * math.pi / LEAD
    data = folder / "data"
    data.mkdir(parents=True)
    t = np.arange(2500) * DT
    runs: list[dict[str, object]] = []
    forces = {
        "op_A_0001": 30.0 * np.sin(2 * math.pi * 0.7 * t)
        + 12.0 * np.sign(np.sin(2 * math.pi * 2.1 * t)),
        "op_A_0002": np.where((t > 0.3) & (t < 2.5), 25.0, -20.0) * (t > 0.1),
        "op_B_0003": 40.0 * np.sin(2 * math.pi * 1.3 * t) ** 3,
        "op_B_0004": 22.0 * np.sign(np.sin(2 * math.pi * 0.9 * t + 0.4)),
        "stuck_0005": 5.0 * np.sin(2 * math.pi * 1.0 * t),  # below break-away: never moves
    }
    for k, (name, f) in enumerate(forces.items()):
        q = _simulate(f, v0=0.08 if k == 2 else 0.0, limit_N=limit_N)  # op_B_0003: mid-motion
        counts = np.floor(q * n_tr / (2 * math.pi) * COUNTS)
        current = f / (KT * n_tr) + rng.normal(0, 0.002, f.size)
        if mat:
            scipy.io.savemat(
                data / f"{name}.mat",
                {"tt": t[:, None], "iq": current[:, None], "enc": counts[:, None]},
            )
            runs.append(
                {
                    "file": f"data/{name}.mat",
                    "columns": {"time": "tt", "input": "iq", "position": "enc"},
                }
            )
        else:
            temp = 25.0 + np.random.default_rng(k).normal(0, 0.1, f.size)
            table = np.column_stack([t * 1e3, temp, current, counts])
            np.savetxt(
                data / f"{name}.csv", table, delimiter=";", header="t_ms;temp_C;Iq;enc", comments=""
            )
            runs.append(
                {
                    "file": f"data/{name}.csv",
                    "columns": {"time": "t_ms", "input": "Iq", "position": "enc"},
                    "units": {"time": "ms", "input": "A", "position": "counts"},
                }
            )
        runs[-1].update({"position_side": "motor", "counts_per_unit": COUNTS / (2 * math.pi)})
        if mat:
            runs[-1]["units"] = {"position": "counts"}
    desc = {
        "joint": {
            "name": "axis",
            "kind": "prismatic",
            "transmission": {"kind": "ball_screw", "lead_m_per_rev": LEAD},
        },
        "input": {"kind": "current", "Kt_N_m_per_A": KT},
        "sample_period_s": 2e-3,
        "runs": runs,
    }
    path = folder / "desc" / "axis.yaml"
    path.parent.mkdir()
    for r in runs:
        r["file"] = "../" + str(r["file"])
    path.write_text(yaml.safe_dump(desc, sort_keys=False).replace("0.002", "2e-03"), "utf-8")
    return path


@pytest.fixture(scope="module")
def csv_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write_set(tmp_path_factory.mktemp("csv"))


def test_schema_is_current() -> None:
    assert json.loads(SCHEMA_PATH.read_text()) == json.loads(json.dumps(schema_document()))


def test_description_reads_user_columns_units_and_relative_paths(csv_set: Path) -> None:
    ls = load_logset(csv_set)
    assert ls.kind == "prismatic" and ls.input_kind == "current" and len(ls.runs) == 5
    assert ls.position_quantum == pytest.approx(LEAD / COUNTS)
    run = ls.runs[0]
    assert run.dt_s == pytest.approx(DT)  # ms converted
    assert "temp_C" in run.extra  # unmapped columns kept, ignored
    # current → motor torque → load force through the screw
    assert ls.input_gain == pytest.approx(KT * 2 * math.pi / LEAD)


def test_mat_files_read_the_same(tmp_path: Path, csv_set: Path) -> None:
    a = load_logset(csv_set)
    b = load_logset(_write_set(tmp_path / "mat", mat=True))
    assert np.allclose(a.runs[1].position, b.runs[1].position)
    assert np.allclose(a.runs[1].force, b.runs[1].force)


def test_idim_recovers_the_joint(csv_set: Path) -> None:
    ls = load_logset(csv_set)
    res = idim(ls, ls.runs, "asymmetric")
    got = dict(zip(res.names, res.values, strict=True))
    assert got["mass"] == pytest.approx(TRUE["mass"], rel=0.05)
    assert got["coulomb_pos"] == pytest.approx(TRUE["fc_pos"], rel=0.1)
    assert got["coulomb_neg"] == pytest.approx(TRUE["fc_neg"], rel=0.1)
    assert got["viscous_pos"] == pytest.approx(TRUE["fv_pos"], rel=0.1)
    assert got["viscous_neg"] == pytest.approx(TRUE["fv_neg"], rel=0.1)


def test_identify_cli_uses_the_stuck_run_and_reports_load_side(csv_set: Path) -> None:
    result = CliRunner().invoke(app, ["identify", str(csv_set), "--json", "-"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout[result.stdout.index("{") :])
    side = doc["load_side"]
    for key in (
        "mass_kg",
        "coulomb_pos_N",
        "coulomb_neg_N",
        "viscous_pos_N_s_per_m",
        "viscous_neg_N_s_per_m",
        "offset_N",
    ):
        assert key in side
    assert side["mass_kg"] == pytest.approx(TRUE["mass"], rel=0.05)
    assert any("never moved" in n for n in doc["notes"])  # the stuck run bounds the break-away
    assert doc["model"]["stiction_N"] >= 5.0 * 0.99


def _bad(csv_set: Path, tmp_path: Path, edit: object) -> tuple[int, str]:
    doc = yaml.safe_load(csv_set.read_text())
    edit(doc)  # type: ignore[operator]
    bad = csv_set.parent / f"bad_{abs(hash(str(doc))) % 10**8}.yaml"
    bad.write_text(yaml.safe_dump(doc), "utf-8")
    result = CliRunner().invoke(app, ["identify", str(bad)])
    return result.exit_code, result.output


@pytest.mark.parametrize(
    ("case", "words"),
    [
        ("missing column", "columns.position"),
        ("wrong unit", "units.input"),
        ("unreadable file", "missing file"),
        ("a folder as the file", "a folder, not a log file (runs[0].file)"),
        ("missing role", "columns"),
    ],
)
def test_errors_name_the_file_and_field(
    csv_set: Path, tmp_path: Path, case: str, words: str
) -> None:
    def edit(doc: dict[str, object]) -> None:
        run = doc["runs"][0]  # type: ignore[index]
        if case == "missing column":
            run["columns"]["position"] = "encoder_typo"
        elif case == "wrong unit":
            run["units"]["input"] = "m"
        elif case == "unreadable file":
            run["file"] = "../data/nothing.csv"
        elif case == "a folder as the file":
            run["file"] = "."
        else:
            del run["columns"]["time"]

    code, out = _bad(csv_set, tmp_path, edit)
    assert code == 2, out
    assert words in out and "Traceback" not in out
    with pytest.raises(DatasetError):
        doc = yaml.safe_load(csv_set.read_text())
        edit(doc)
        p = csv_set.parent / "bad_direct.yaml"
        p.write_text(yaml.safe_dump(doc), "utf-8")
        load_logset(p)


def test_yaml_exponent_numbers_are_numbers(tmp_path: Path, csv_set: Path) -> None:
    text = csv_set.read_text()
    assert "2e-03" in text  # written without a dot: YAML 1.1 would read a string
    assert load_logset(csv_set).runs[0].dt_s == pytest.approx(2e-3)


# --------------------------------------------------------------------------- EMPS


def _emps() -> Path:
    env = os.environ.get("PLANNER_SHARED_DIR")
    base = Path(env) if env else Path(__file__).resolve().parents[2] / "shared"
    if not (base / "datasets" / "real" / "emps" / "DATA_EMPS.mat").is_file():
        pytest.skip("shared/datasets/real/emps is not beside the checkout")
    return Path(__file__).resolve().parents[1] / "missions" / "joint_logs" / "emps.yaml"


PUBLISHED_ASYM = {  # Janot, Gautier & Brunot 2019, section 4.2 (and 3.4 for the offset)
    "mass_kg": 95.1540,
    "viscous_pos_N_s_per_m": 166.7061,
    "viscous_neg_N_s_per_m": 240.4236,
    "coulomb_pos_N": 20.1440,
    "coulomb_neg_N": 20.6277,
    "offset_N": -3.1648,
}


def test_emps_identify_matches_the_published_fit() -> None:
    path = _emps()
    t0 = time.perf_counter()
    result = CliRunner().invoke(app, ["identify", str(path), "--json", "-"])
    assert result.exit_code == 0, result.output
    assert time.perf_counter() - t0 < 120.0
    doc = json.loads(result.stdout[result.stdout.index("{") :])
    for key, want in PUBLISHED_ASYM.items():
        assert doc["load_side"][key] == pytest.approx(want, rel=0.05), key
    assert not doc["at_bound"]


def test_emps_discrepancy_tests_on_the_pulses_run(tmp_path: Path) -> None:
    path = _emps()
    ref = path.parent / "emps_published.yaml"
    out = tmp_path / "d.json"
    t0 = time.perf_counter()
    args = ["discrepancy", str(path), "--json", str(out), "--score-model", str(ref)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert time.perf_counter() - t0 < 120.0
    doc = json.loads(out.read_text())
    assert doc["test_runs"] == ["DATA_EMPS_PULSES"]
    assert "force" in doc["gap_metric"]  # closed loop: a metric that sees the plant
    assert doc["gap_after"] <= doc["reference_gap"]
    assert doc["verdict"] in ("compliance", "unexplained")  # never a term without meaning
    assert doc["gap_before"] > doc["noise_floor"]
    for key in ("verdict", "noise_floor", "test_runs", "per_run", "load_side", "reference_gap"):
        assert key in doc


@pytest.fixture(scope="module")
def complete_model_doc(csv_set: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("complete") / "d.json"
    result = CliRunner().invoke(app, ["discrepancy", str(csv_set), "--json", str(out)])
    assert result.exit_code == 0, result.output
    doc: dict[str, Any] = json.loads(out.read_text())
    return doc


def test_complete_model_gives_none_at_the_noise_floor(complete_model_doc: dict[str, Any]) -> None:
    # the set's joint is exactly the nominal structure (asymmetric friction, stiction): the
    # verdict is none, and only because the test gap is within the floor's 95 % prediction bound
    # (bootstrap replicates, each its own noise draw and refit, simulated finer than the
    # evaluator's step: a continuous rig) — the data themselves set it
    doc = complete_model_doc
    assert doc["verdict"] == "none", (doc["gap_before"], doc["noise_floor"], doc["candidates"])
    assert doc["gap_before"] <= doc["noise_floor_bound"]
    reps = doc["noise_floor_replicates"]
    assert len(reps) == 8 and doc["noise_floor_level"] == 0.95
    assert doc["noise_floor"] == pytest.approx(float(np.median(reps)))
    # the bound is the replicates' own spread, not a loose factor
    assert doc["noise_floor_bound"] <= max(reps) * 1.5


def test_clear_hidden_effect_is_never_none(tmp_path: Path) -> None:
    # the same axis behind a drive that delivers at most 25 N of the commanded 40: a gap far
    # above the floor's bound, whatever its spread; never ``none``, and the effect is named
    path = _write_set(tmp_path, limit_N=25.0)
    out = tmp_path / "d.json"
    result = CliRunner().invoke(app, ["discrepancy", str(path), "--json", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    assert doc["gap_before"] > 3.0 * doc["noise_floor_bound"], (
        doc["gap_before"],
        doc["noise_floor"],
    )
    assert doc["verdict"] == "saturation", doc["candidates"]
    assert doc["gap_after"] <= 0.5 * doc["gap_before"]


def test_floor_bound_covers_one_more_replicate_at_its_level() -> None:
    # the bound is a prediction bound: a new draw from the replicates' distribution falls under
    # it with the stated probability, whatever the spread (log-normal draws, 8 replicates)
    from planner.ident.noise_floor import FLOOR_LEVEL, _prediction_bound

    rng = np.random.default_rng(5)
    for sd in (0.1, 0.4):
        hits = 0
        trials = 4000
        for _ in range(trials):
            g = np.exp(rng.normal(-10.0, sd, 9))
            _, bound, _ = _prediction_bound(list(g[:8]), FLOOR_LEVEL)
            hits += bool(g[8] <= bound)
        assert abs(hits / trials - FLOOR_LEVEL) < 0.012, (sd, hits / trials)


def test_complete_model_is_never_given_a_missing_effect(complete_model_doc: dict[str, Any]) -> None:
    # whatever the floor, a joint of exactly the nominal structure must not be given an effect
    doc = complete_model_doc
    assert doc["verdict"] in ("none", "unexplained"), doc["candidates"]
    assert doc["gap_before"] <= 2.0 * doc["noise_floor"]
    assert set(doc["per_run"]) == set(doc["test_runs"])
    assert not set(doc["test_runs"]) & set(doc["fit_runs"]) and not set(doc["test_runs"]) & set(
        doc["select_runs"]
    )
    assert "m at the joint" in doc["gap_metric"]


@pytest.mark.parametrize(
    ("doc", "prismatic"),
    [
        ({"inertia_kg_m2": 2.0, "coulomb_Nm": -3.0, "viscous_Nm_s_per_rad": 4.0}, False),
        ({"mass_kg": 2.0, "coulomb_N": 3.0, "viscous_N_s_per_m": 4.0}, True),
        ({"mass": 2.0, "coulomb": 3.0, "viscous": 4.0}, True),
    ],
)
def test_model_values_with_one_value_for_both_senses(
    doc: dict[str, object], prismatic: bool
) -> None:
    """A user writes a symmetric model with the SI names of its joint kind (a nominal_model or a
    --score-model file): both senses get it, the Coulomb level as a magnitude."""
    from planner.ident.models import params_from_mapping

    p = params_from_mapping(doc, "model.yaml", 0.0)
    assert (p.mass, p.coulomb_pos, p.coulomb_neg) == (2.0, 3.0, 3.0)
    assert (p.viscous_pos, p.viscous_neg) == (4.0, 4.0)


def test_model_values_reject_a_viscous_level_in_force_units() -> None:
    from planner.ident.models import params_from_mapping

    with pytest.raises(DatasetError, match="missing model values"):
        params_from_mapping({"mass": 1.0, "coulomb": 1.0, "viscous_N": 1.0}, "m.yaml", 0.0)
