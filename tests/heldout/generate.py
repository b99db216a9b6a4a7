"""Write held-out data sets: one folder of runs + a description YAML per case, truth apart.

Usage (from the repository root)::

    PYTHONPATH=tests python -m heldout.generate --seed 7 --out /tmp/heldout [--cases 0,13,4]

Layout: ``OUT/sets/<case>/description.yaml`` with the run files beside it (CSV, some MATLAB
``.mat``), and ``OUT/truth/<case>.json`` (the hidden effect, its parameters and every true plant
value): the evaluated tool is given only the ``sets`` folder. A folder this generator did not
write (no ``.heldout`` marker) is never overwritten.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
import zlib
from pathlib import Path

import numpy as np
import scipy.io
import yaml

from .cases import CASE_TABLE, Case, draw_cases
from .sim import Record, simulate
from .visibility import unexplained_torque_ratio

__all__ = ["case_description", "main", "simulate_case", "write_case"]

MARKER = ".heldout"


def _sig(x: float, digits: int = 5) -> float:
    """A catalogue-style value: ``digits`` significant digits."""
    return float(f"{x:.{digits}g}")


def simulate_case(case: Case) -> list[Record]:
    """Simulate every run of ``case`` (deterministic: each run has its own noise stream)."""
    records = []
    for k, run in enumerate(case.runs):
        rng = np.random.default_rng([zlib.crc32(case.name.encode()), k])
        ref = None
        if run.reference is not None:
            y0 = case.sensor.read(run.theta0_rad, run.theta0_rad, case.plant.ratio)
            ref = y0 + run.reference
        records.append(
            simulate(
                case.plant,
                case.sensor,
                sample_period_s=case.sample_period_s,
                n_samples=run.n,
                rng=rng,
                command=run.command,
                reference=ref,
                controller=case.controller,
                record_from=run.record_from,
                input_noise=case.input_noise,
                drive_noise=case.drive_noise,
                substep_s=case.substep_s,
                theta0_rad=run.theta0_rad,
                time0_s=run.time0_s,
            )
        )
    return records


def _position_scale(case: Case) -> float:
    """Factor from the sensor's report (SI) to the file's position unit."""
    unit = case.position_unit
    if unit == "deg":
        return 180.0 / math.pi
    if unit == "mm":
        return 1000.0
    if unit == "counts":
        return case.sensor.counts_per_rev / (2 * math.pi)
    return 1.0


def _input_scale(case: Case) -> float:
    """Factor from the command (V) to the logged input unit (A for a current logged in A)."""
    return case.drive_gain if case.input_unit == "A" else 1.0


def case_description(case: Case) -> dict[str, object]:
    """The description YAML document of ``case`` (the project's dataset-description format)."""
    rig = case.rig
    prismatic = rig.spec.kind == "prismatic"
    inp: dict[str, object] = {"kind": case.input_kind, "saturation": case.saturation}
    if case.input_kind == "voltage":
        inp["motor"] = {
            "Km_Nm_per_A": _sig(rig.Km),
            "Kb_V_s_per_rad": _sig(rig.Kb),
            "Ra_ohm": _sig(rig.Ra),
            "J_rotor_kg_m2": _sig(rig.J_rotor),
        }
    elif case.input_kind == "current" and case.input_unit == "A":
        inp.update(drive_gain=1.0, drive_gain_unit="A/A", Kt_N_m_per_A=_sig(rig.Km))
        inp["saturation"] = _sig(case.saturation * case.drive_gain, 6)
    elif case.input_kind == "current":
        inp.update(
            drive_gain=_sig(case.drive_gain), drive_gain_unit="A/V", Kt_N_m_per_A=_sig(rig.Km)
        )
    elif case.input_kind == "force":
        inp.update(drive_gain=_sig(case.drive_gain), drive_gain_unit="N/V")
    else:
        inp.update(drive_gain=_sig(case.drive_gain), drive_gain_unit="N*m/V")
    n = rig.ratio
    rng = np.random.default_rng([zlib.crc32(case.name.encode()), 999])
    f = lambda: float(rng.uniform(0.7, 1.3))  # noqa: E731  (catalogue nominal, not the unit)
    # joint-side SI, by sense (the names of the load_side JSON), symmetric values
    fc, fv = rig.coulomb_Nm * n * f(), rig.viscous_Nm_s_per_rad * n * n * f()
    if prismatic:
        nominal = {"mass_kg": _sig(rig.J_total * n * n * f(), 4)}
        nominal |= {f"coulomb_{s}_N": _sig(fc, 4) for s in ("pos", "neg")}
        nominal |= {f"viscous_{s}_N_s_per_m": _sig(fv, 4) for s in ("pos", "neg")}
    else:
        nominal = {"inertia_kg_m2": _sig(rig.J_total * n * n * f(), 4)}
        nominal |= {f"coulomb_{s}_Nm": _sig(fc, 4) for s in ("pos", "neg")}
        nominal |= {f"viscous_{s}_Nm_s_per_rad": _sig(fv, 4) for s in ("pos", "neg")}
    doc: dict[str, object] = {
        "description": f"{rig.spec.joint} test rig, single joint, logs as recorded by the operator",
        "joint": {
            "name": rig.spec.joint,
            "kind": rig.spec.kind,
            "transmission": dict(rig.spec.transmission),
        },
        "input": inp,
        "sample_period_s": case.sample_period_s,
        "nominal_model": nominal,
    }
    if case.sensor.side == "motor":
        doc["encoder"] = {"counts_per_motor_rev": case.sensor.counts_per_rev}
    else:
        doc["encoder"] = {"quantum": 2 * math.pi / case.sensor.counts_per_rev}
    c = case.controller
    if c is not None:
        doc["controller"] = {
            "kind": "pid" if c.ki else "pd",
            "form": "cascade",
            "kp": _sig(c.kp, 6),
            "kv": _sig(c.kv * _input_scale(case), 6),
            "ki": c.ki,
            "speed_estimate": c.speed_estimate,
            "output_limit": None
            if c.output_limit is None
            else _sig(c.output_limit * _input_scale(case), 6),
            "gains_side": "joint" if case.sensor.report == "joint" else "motor",
        }
    runs = []
    pos_unit = case.position_unit
    for run in case.runs:
        cols = {
            "time": case.columns["time"],
            "input": case.columns["input"],
            "position": case.columns["position"],
        }
        units = {"time": "s", "input": case.input_unit, "position": pos_unit}
        if run.reference is not None:
            cols["reference"] = case.columns["reference"]
            units["reference"] = pos_unit
            if run.command is not None:
                cols["pulses"] = "pulse"
                units["pulses"] = case.input_unit
        spec: dict[str, object] = {"file": run.file, "columns": cols, "units": units}
        spec["position_side"] = case.sensor.side
        if pos_unit == "counts":
            spec["counts_per_unit"] = _sig(case.sensor.counts_per_rev / (2 * math.pi), 10)
        runs.append(spec)
    doc["runs"] = runs
    return doc


def _write_run(path: Path, case: Case, rec: Record, run_index: int) -> None:
    cols = case.columns
    scale = _position_scale(case)
    pos = rec.position * scale
    table: dict[str, np.ndarray] = {
        cols["time"]: rec.time_s,
        cols["input"]: rec.command * _input_scale(case),
    }
    table[cols["position"]] = np.rint(pos) if case.position_unit == "counts" else pos
    if rec.reference is not None:
        table[cols["reference"]] = rec.reference * scale
        run = case.runs[run_index]
        if run.command is not None:
            table["pulse"] = run.command[run.record_from :] * _input_scale(case)
    rng = np.random.default_rng([zlib.crc32(case.name.encode()), 1000 + run_index])
    n = rec.time_s.size
    for name in case.extra_columns:
        if name == "temp_C":
            table[name] = 24.0 + 0.002 * np.cumsum(rng.normal(size=n))
        elif name == "sample":
            table[name] = np.arange(n, dtype=float)
        elif name == "i_meas_A":
            table[name] = rec.current_A + rng.normal(0.0, 0.05, n)
        else:
            table[name] = rng.normal(size=n)
    if path.suffix == ".mat":
        scipy.io.savemat(
            path, {k: np.asarray(v, dtype=float).reshape(-1, 1) for k, v in table.items()}
        )
        return
    fmt = []
    for k in table:
        if k == cols["time"]:
            fmt.append("%.6f")
        elif k == cols["position"] and case.position_unit == "counts":
            fmt.append("%d")
        else:
            fmt.append("%.9g")
    data = np.column_stack([np.asarray(v, dtype=float) for v in table.values()])
    np.savetxt(path, data, delimiter=",", header=",".join(table), comments="", fmt=fmt)


def _jsonable(x: object) -> object:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {k: _jsonable(v) for k, v in dataclasses.asdict(x).items()}
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.floating | np.integer):
        return x.item()
    return x


def write_case(case: Case, out: Path, seed: int) -> Path:
    """Simulate and write ``case`` under ``out``; returns the description file."""
    folder = out / "sets" / case.name
    if folder.exists():
        if not (folder / MARKER).is_file():
            raise SystemExit(
                f"{folder}: exists and was not written by heldout.generate; choose another --out"
            )
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    (folder / MARKER).write_text("written by tests/heldout/generate.py\n", encoding="utf-8")
    records = simulate_case(case)
    for k, (run, rec) in enumerate(zip(case.runs, records, strict=True)):
        _write_run(folder / run.file, case, rec, k)
    desc = folder / "description.yaml"
    desc.write_text(yaml.safe_dump(case_description(case), sort_keys=False), encoding="utf-8")
    truth_dir = out / "truth"
    truth_dir.mkdir(parents=True, exist_ok=True)
    truth = {
        "case": case.name,
        "seed": seed,
        "effect": case.effect,
        "accepted": list(case.accepted),
        "effect_params": case.effect_params,
        "conditions": case.conditions,
        "unexplained_torque_ratio": unexplained_torque_ratio(case, records),
        "sample_period_s": case.sample_period_s,
        "input_noise_V": case.input_noise,
        "drive_noise_V": case.drive_noise,
        "plant": _jsonable(case.plant),
        "sensor": _jsonable(case.sensor),
        "controller": _jsonable(case.controller),
        "runs": [
            {
                "file": r.file,
                "kind": r.kind,
                "record_from": r.record_from,
                "samples": r.n - r.record_from,
            }
            for r in case.runs
        ],
    }
    (truth_dir / f"{case.name}.json").write_text(
        json.dumps(truth, indent=2) + "\n", encoding="utf-8"
    )
    return desc


def _select(spec: str | None) -> list[int] | None:
    if not spec:
        return None
    out: list[int] = []
    for tok in spec.split(","):
        tok = tok.strip()
        if tok.isdigit():
            out.append(int(tok))
        else:
            out.extend(i for i, row in enumerate(CASE_TABLE) if row[0] == tok)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="heldout.generate", description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True, help="seed of every random draw")
    ap.add_argument("--out", type=Path, required=True, help="output folder (sets/ and truth/)")
    ap.add_argument("--cases", default=None, help="indices or effect names, comma separated")
    a = ap.parse_args(argv)
    for case in draw_cases(a.seed, _select(a.cases)):
        desc = write_case(case, a.out, a.seed)
        print(f"{case.name:45s} {', '.join(case.conditions)}  → {desc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
