"""The plant input between samples (``input.hold``): held (zoh) or interpolated (linear).

A joint driven by a *continuous* supply voltage (chirps, smooth sums of sines, steps at random
instants between samples) is simulated by a plain Euler loop written here (not the project's
plant), at 50 µs, from the continuous voltage; the log holds that voltage sampled at 1 kHz with
a little noise, and a 2000-count motor encoder. Described as ``linear`` (what it is), the
complete nominal model is answered ``none``; described as ``zoh``, the kernel's reconstruction
(a half-sample delay on a smooth input) leaves a test gap well above the linear one. The kernel
itself is checked on a closed form (a ramp force on a free mass), the reverse case (a held
staircase is best described ``zoh``) and the errors of a bad value."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from numpy.typing import NDArray
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import DatasetError
from planner.ident.description import load_logset
from planner.ident.example import make_example_dataset
from planner.ident.plant import PlantParams, simulate_plant, simulate_windows

FloatArray = NDArray[np.float64]

# a geared revolute joint behind a DC motor, joint side (assumed: a small arm joint)
KM, KB, RA, RATIO = 0.05, 0.05, 1.0, 50.0
GAIN = RATIO * KM / RA  # N·m per V at the joint
BEMF = RATIO**2 * KM * KB / RA  # N·m·s/rad at the joint
M = 0.5  # kg·m²
FC_POS, FC_NEG, FV_POS, FV_NEG, FS = 0.8, 0.7, 0.5, 0.6, 1.0
COUNTS = 2000  # per motor rev
DT = 1e-3
SUB = 20  # substeps of the independent simulation (50 µs)
N = 3000  # samples per run (3 s)


def _joint(u_sub: FloatArray) -> FloatArray:
    """Joint angle at each sample (shape (N,)) under the drive voltage ``u_sub`` given at every
    substep midpoint (shape (N·SUB,)): M·q̈ = GAIN·V − BEMF·q̇ − friction, stick-slip as a
    switch (at rest while |torque| ≤ FS; a speed crossing zero stops there)."""
    h = DT / SUB
    q = v = 0.0
    out = np.empty(N)
    for k in range(N):
        out[k] = q
        for j in range(SUB):
            f = GAIN * float(u_sub[k * SUB + j]) - BEMF * v
            if v == 0.0 and abs(f) <= FS:
                continue
            s = math.copysign(1.0, v if v != 0.0 else f)
            fr = (FC_POS + FV_POS * v) if s > 0 else (-FC_NEG + FV_NEG * v)
            v_new = v + h * (f - fr) / M
            v = 0.0 if v_new * s < 0 else v_new
            q += h * v
    return out


def _programs(rng: np.random.Generator) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Run name → (voltage at the samples, voltage at the substep midpoints), V: one continuous
    signal evaluated at both."""
    t_k = np.arange(N) * DT
    t_s = (np.arange(N * SUB) + 0.5) * DT / SUB

    def both(fn: Any) -> tuple[FloatArray, FloatArray]:
        return np.asarray(fn(t_k), dtype=np.float64), np.asarray(fn(t_s), dtype=np.float64)

    progs: dict[str, tuple[FloatArray, FloatArray]] = {}
    for k, (f0, f1, amp) in enumerate([(0.5, 8.0, 6.0), (1.0, 12.0, 7.0), (0.3, 5.0, 5.0)]):
        rate = (f1 - f0) / (N * DT)

        def chirp(t: FloatArray, f0: float = f0, rate: float = rate, amp: float = amp) -> Any:
            return amp * np.sin(2 * math.pi * (f0 * t + 0.5 * rate * t**2))

        progs[f"chirp_{k}.csv"] = both(chirp)
    for k in range(3):
        fr = rng.uniform(0.4, 3.0, 3)
        ph = rng.uniform(0, 2 * math.pi, 3)

        def sines(t: FloatArray, fr: FloatArray = fr, ph: FloatArray = ph) -> Any:
            return sum(2.5 * np.sin(2 * math.pi * f * t + p) for f, p in zip(fr, ph, strict=True))

        progs[f"sines_{k}.csv"] = both(sines)
    for k in range(2):
        edges = np.cumsum(rng.uniform(0.15, 0.5, 30))  # instants between samples
        levels = rng.uniform(-6.0, 6.0, edges.size + 1)

        def steps(t: FloatArray, e: FloatArray = edges, lv: FloatArray = levels) -> Any:
            return lv[np.searchsorted(e, t)]

        progs[f"steps_{k}.csv"] = both(steps)
    return progs


def _write_set(folder: Path, hold: str) -> Path:
    rng = np.random.default_rng(20261218)
    folder.mkdir(parents=True)
    runs = []
    for name, (u_k, u_s) in _programs(rng).items():
        q = _joint(u_s)
        counts = np.floor(q * RATIO / (2 * math.pi) * COUNTS + rng.uniform())
        v_meas = u_k + rng.normal(0.0, 0.02, N)  # the supply's voltage as an ADC read it
        table = np.column_stack([np.arange(N) * DT, v_meas, counts])
        np.savetxt(folder / name, table, delimiter=",", header="t,v,enc", comments="")
        runs.append(
            {
                "file": name,
                "columns": {"time": "t", "input": "v", "position": "enc"},
                "units": {"position": "counts"},
                "position_side": "motor",
                "counts_per_unit": COUNTS / (2 * math.pi),
            }
        )
    desc = {
        "joint": {"name": "wrist", "transmission": {"kind": "gear", "ratio": RATIO}},
        "input": {
            "kind": "voltage",
            "hold": hold,
            "motor": {"Km_Nm_per_A": KM, "Kb_V_s_per_rad": KB, "Ra_ohm": RA},
        },
        "encoder": {"counts_per_motor_rev": COUNTS},
        "runs": runs,
    }
    path = folder / "wrist.yaml"
    path.write_text(yaml.safe_dump(desc, sort_keys=False), "utf-8")
    return path


def _discrepancy(path: Path) -> dict[str, Any]:
    out = path.with_suffix(".json")
    result = CliRunner().invoke(app, ["discrepancy", str(path), "--json", str(out)])
    assert result.exit_code == 0, result.output
    doc: dict[str, Any] = json.loads(out.read_text())
    return doc


@pytest.fixture(scope="module")
def continuous_sets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("hold")
    linear = _write_set(base / "linear", "linear")
    zoh = base / "zoh"
    zoh.mkdir()
    doc = yaml.safe_load(linear.read_text())
    doc["input"]["hold"] = "zoh"
    for r in doc["runs"]:
        r["file"] = f"../linear/{r['file']}"  # the same files, described as held
    (zoh / "wrist.yaml").write_text(yaml.safe_dump(doc, sort_keys=False), "utf-8")
    return {"linear": linear, "zoh": zoh / "wrist.yaml"}


@pytest.fixture(scope="module")
def answers(continuous_sets: dict[str, Path]) -> dict[str, dict[str, Any]]:
    return {k: _discrepancy(p) for k, p in continuous_sets.items()}


def test_sampled_continuous_input_described_linear_gives_none(
    answers: dict[str, dict[str, Any]],
) -> None:
    doc = answers["linear"]
    assert doc["verdict"] == "none", (doc["gap_before"], doc["noise_floor_bound"])
    assert doc["gap_before"] <= doc["noise_floor_bound"]


def test_the_same_logs_described_zoh_leave_a_larger_gap(
    continuous_sets: dict[str, Path], answers: dict[str, dict[str, Any]]
) -> None:
    lin = load_logset(continuous_sets["linear"])
    zoh = load_logset(continuous_sets["zoh"])
    assert lin.input_hold == "linear" and zoh.input_hold == "zoh"
    assert all(np.array_equal(a.force, b.force) for a, b in zip(lin.runs, zoh.runs, strict=True))
    doc_lin, doc_zoh = answers["linear"], answers["zoh"]
    # a half-sample delay on a smooth input: the held reconstruction's best nominal fit stays
    # well away from the data (measured: see the report hold5), where the linear one is at
    # its floor
    assert doc_zoh["gap_before"] > 1.5 * doc_lin["gap_before"], (
        doc_zoh["gap_before"],
        doc_lin["gap_before"],
    )
    assert doc_zoh["verdict"] != "none"


# --------------------------------------------------------------------------- the kernel


def _free_mass() -> PlantParams:
    return PlantParams(mass=2.0, coulomb_pos=0.0, coulomb_neg=0.0, viscous_pos=0.0, viscous_neg=0.0)


def test_linear_input_integrates_a_sampled_ramp_exactly_enough() -> None:
    # F(t) = a·t sampled every dt on a free mass from rest: q(t) = a·t³/(6M). Held, the force
    # lags half a sample (q error ≈ a·dt·t²/(4M)); interpolated, only the integrator's error.
    a, dt, n = 3.0, 1e-3, 2000
    t = np.arange(n) * dt
    exact = a * t**3 / (6.0 * 2.0)
    held = simulate_plant(_free_mass(), dt, force_cmd=a * t, substeps=64).position
    lin = simulate_plant(_free_mass(), dt, force_cmd=a * t, substeps=64, linear_input=True)
    err_held = float(np.max(np.abs(held - exact)))
    err_lin = float(np.max(np.abs(lin.position - exact)))
    assert err_held == pytest.approx(a * dt * t[-1] ** 2 / (4.0 * 2.0), rel=0.03)
    assert err_lin < 0.05 * err_held
    # the windows agree with the whole run when restarted from the whole run's own state
    starts = np.array([0, 700, 1400], dtype=np.int64)
    w = simulate_windows(
        _free_mass(),
        dt,
        a * t,
        starts,
        lin.position[starts],
        lin.speed[starts],
        substeps=64,
        linear_input=True,
    )
    assert np.allclose(w, lin.position, rtol=0.0, atol=1e-12)


def test_held_staircase_is_best_described_zoh() -> None:
    # the reverse: a drive that holds each sample (steps on the sample grid); the kernel's
    # held reconstruction reproduces a finer held run, the interpolated one leads it
    p = PlantParams(
        mass=0.5, coulomb_pos=0.8, coulomb_neg=0.7, viscous_pos=0.5, viscous_neg=0.6, stiction=1.0
    )
    dt = 1e-3
    rng = np.random.default_rng(1)
    u = np.repeat(rng.uniform(-15.0, 15.0, 20), 100)
    truth = simulate_plant(p, dt / 10, force_cmd=np.repeat(u, 10), substeps=4).position[::10]
    held = simulate_plant(p, dt, force_cmd=u, substeps=40).position
    lin = simulate_plant(p, dt, force_cmd=u, substeps=40, linear_input=True).position
    e_held = float(np.sqrt(np.mean((held - truth) ** 2)))
    e_lin = float(np.sqrt(np.mean((lin - truth) ** 2)))
    assert e_held < 0.1 * e_lin


# --------------------------------------------------------------------------- descriptions


def test_bad_hold_names_the_file_and_field(continuous_sets: dict[str, Path]) -> None:
    doc = yaml.safe_load(continuous_sets["linear"].read_text())
    doc["input"]["hold"] = "cubic"
    bad = continuous_sets["linear"].with_name("bad_hold.yaml")
    bad.write_text(yaml.safe_dump(doc), "utf-8")
    with pytest.raises(DatasetError, match=r"input\.hold"):
        load_logset(bad)
    result = CliRunner().invoke(app, ["identify", str(bad)])
    assert result.exit_code == 2
    assert "bad_hold.yaml" in result.output and "input.hold" in result.output
    assert "Traceback" not in result.output


def test_old_format_hold_key(tmp_path: Path) -> None:
    made = make_example_dataset(tmp_path / "ex", seed=3, step_run_s=0.5, long_run_s=1.0)
    assert load_logset(made.path).input_hold == "zoh"  # the default (the format's held steps)
    manifest = made.path / "dataset.yaml"
    doc = yaml.safe_load(manifest.read_text())
    doc["input_hold"] = "linear"
    manifest.write_text(yaml.safe_dump(doc, sort_keys=False), "utf-8")
    assert load_logset(made.path).input_hold == "linear"
    doc["input_hold"] = "foh"
    manifest.write_text(yaml.safe_dump(doc, sort_keys=False), "utf-8")
    result = CliRunner().invoke(app, ["identify", str(made.path)])
    assert result.exit_code == 2
    assert "dataset.yaml" in result.output and "input_hold" in result.output


def test_a_run_may_override_the_sets_hold(continuous_sets: dict[str, Path]) -> None:
    doc = yaml.safe_load(continuous_sets["linear"].read_text())
    doc["input"]["hold"] = "zoh"
    doc["runs"][0]["hold"] = "linear"
    path = continuous_sets["linear"].with_name("mixed.yaml")
    path.write_text(yaml.safe_dump(doc), "utf-8")
    ls = load_logset(path)
    assert ls.input_hold == "zoh"
    assert [ls.linear_for(r) for r in ls.runs] == [True] + [False] * (len(ls.runs) - 1)
    assert ls.runs[0].segment(0, 100, "part", "fit").hold == "linear"


def test_shared_forearm_described_run_by_run_gives_none() -> None:
    # the shared complete-model set mixes step programs switched on the sample grid (held)
    # with a chirp, a triangle and steps between samples (interpolated); described so
    # (missions/joint_logs/forearm_example_holds.yaml) the complete model is at its floor.
    # Its old-format folder, one hold for all runs, stays unexplained (tests/test_discrepancy.py)
    shared = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "joint_logs"
    if not (shared / "forearm_example" / "dataset.yaml").is_file():
        pytest.skip("shared/datasets/joint_logs is not beside the checkout")
    desc = Path(__file__).resolve().parents[1] / "missions" / "joint_logs"
    doc = _discrepancy_at(desc / "forearm_example_holds.yaml")
    assert doc["verdict"] == "none", (doc["gap_before"], doc["noise_floor_bound"])
    assert "each run's hold" in doc["gap_metric"]


def _discrepancy_at(path: Path) -> dict[str, Any]:
    result = CliRunner().invoke(app, ["discrepancy", str(path), "--json", "-"])
    assert result.exit_code == 0, result.output
    out: dict[str, Any] = json.loads(result.stdout[result.stdout.index("{") :])
    return out
