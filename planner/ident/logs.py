"""Reader and validator of the joint-log format (``dataset.yaml`` + one CSV per run).

Format (see ``shared/datasets/joint_logs/README.md``)::

    dataset.yaml   joint, motor {Km_Nm_per_A, Kb_V_s_per_rad, Ra_ohm, J_rotor_kg_m2?},
                   transmission {kind, ratio | lead_m_per_rev}?, encoder_counts_per_motor_rev,
                   sample_period_s?, input_hold?: zoh | linear, runs: [file.csv, ...]
    <run>.csv      time_s, voltage_V, motor_angle_rad   (one row per sample, uniform period)

``input_hold`` says how the voltage is reconstructed between samples: ``zoh`` (the default: held
over each sample) or ``linear`` (interpolated: a sampled continuous signal). The format's README
calls the column a measurement of a DC supply's output, but its step programs switch on the
sample grid and are held, and they are most of its runs: on the shared ``forearm_example`` set
``linear`` scores its test runs 2.11× the noise floor against 1.77× held (its chirp alone
fits better interpolated), so the default stays ``zoh`` and a data set whose
voltage is a smooth measured signal says ``input_hold: linear``.

Everything that makes a data set unusable raises :class:`planner.errors.DatasetError` naming the
file and what is wrong (exit code 2 in the CLI).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from planner.errors import DatasetError
from planner.yamlio import YamlFileError, load_yaml

__all__ = ["COLUMNS", "HOLDS", "JointDataset", "MotorConstants", "Run", "read_dataset", "write_run"]

FloatArray = NDArray[np.float64]

COLUMNS = ("time_s", "voltage_V", "motor_angle_rad")
HOLDS = ("zoh", "linear")
_MIN_SAMPLES = 20


@dataclass(frozen=True)
class MotorConstants:
    """Motor constants of the data set (SI): Km N·m/A, Kb V·s/rad, Ra Ω, rotor inertia kg·m²."""

    Km_Nm_per_A: float
    Kb_V_s_per_rad: float
    Ra_ohm: float
    J_rotor_kg_m2: float | None


@dataclass(frozen=True)
class Run:
    """One logged run, every array shape (n,) in sample order.

    Attributes:
        name: the CSV file name.
        path: the CSV file.
        time_s: sample times, s (strictly increasing, uniform).
        voltage_V: logged armature voltage, V.
        motor_angle_rad: encoder motor-shaft angle, rad.
    """

    name: str
    path: Path
    time_s: FloatArray
    voltage_V: FloatArray
    motor_angle_rad: FloatArray

    @property
    def dt_s(self) -> float:
        """Sample period, s."""
        return float((self.time_s[-1] - self.time_s[0]) / (self.time_s.size - 1))

    @property
    def duration_s(self) -> float:
        """Length of the run, s."""
        return float(self.time_s[-1] - self.time_s[0])


@dataclass(frozen=True)
class JointDataset:
    """A validated single-joint data set.

    Attributes:
        path: the data-set folder.
        joint: name of the joint tested (e.g. ``forearm``).
        description: free text from ``dataset.yaml``.
        motor: motor constants.
        transmission_kind: ``harmonic_drive``, ``ball_screw`` or None when not given.
        motor_rad_per_joint_unit: 1/TR (motor rad per joint rad or m), None when not given.
        encoder_counts_per_rev: encoder counts per motor revolution.
        sample_period_s: sample period, s.
        runs: the runs in the order ``dataset.yaml`` lists them.
        input_hold: the voltage between samples: ``zoh`` (held, the default) or ``linear``
            (interpolated: a sampled continuous signal).
    """

    path: Path
    joint: str
    description: str
    motor: MotorConstants
    transmission_kind: str | None
    motor_rad_per_joint_unit: float | None
    encoder_counts_per_rev: float
    sample_period_s: float
    runs: tuple[Run, ...]
    input_hold: Literal["zoh", "linear"] = "zoh"

    @property
    def angle_quantum_rad(self) -> float:
        """One encoder count, rad."""
        return 2.0 * math.pi / self.encoder_counts_per_rev

    @property
    def manifest(self) -> Path:
        """The ``dataset.yaml`` file."""
        return self.path / "dataset.yaml"


def _number(value: object, file: str, key: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DatasetError(file, f"{key} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out) or (positive and out <= 0.0):
        raise DatasetError(file, f"{key} must be a finite number > 0, got {value!r}")
    return out


def _read_manifest(folder: Path) -> dict[str, object]:
    if not folder.is_dir():
        raise DatasetError(str(folder), "no such data-set folder")
    manifest = folder / "dataset.yaml"
    if not manifest.is_file():
        raise DatasetError(
            str(manifest), "missing file", "a data set is a folder with dataset.yaml and CSV runs"
        )
    try:
        data = load_yaml(manifest)  # strict: UTF-8 (BOM or not), no duplicate keys, YAML 1.2
    except YamlFileError as exc:
        where = f"{exc.field}: " if exc.field else ""
        raise DatasetError(str(manifest), f"{where}{exc.problem}", exc.hint) from exc
    if not isinstance(data, dict):
        raise DatasetError(str(manifest), "must be a mapping at the top level")
    return data


def _read_motor(data: dict[str, object], file: str) -> MotorConstants:
    motor = data.get("motor")
    if not isinstance(motor, dict):
        raise DatasetError(
            file,
            "missing motor constants (a 'motor' mapping)",
            "give motor: {Km_Nm_per_A, Kb_V_s_per_rad, Ra_ohm} in SI",
        )
    missing = [k for k in ("Km_Nm_per_A", "Kb_V_s_per_rad", "Ra_ohm") if k not in motor]
    if missing:
        raise DatasetError(
            file, f"missing motor constants: {', '.join(missing)}", "give them in SI under motor:"
        )
    j_rotor = motor.get("J_rotor_kg_m2")
    return MotorConstants(
        Km_Nm_per_A=_number(motor["Km_Nm_per_A"], file, "motor.Km_Nm_per_A"),
        Kb_V_s_per_rad=_number(motor["Kb_V_s_per_rad"], file, "motor.Kb_V_s_per_rad"),
        Ra_ohm=_number(motor["Ra_ohm"], file, "motor.Ra_ohm"),
        J_rotor_kg_m2=None if j_rotor is None else _number(j_rotor, file, "motor.J_rotor_kg_m2"),
    )


def _read_transmission(data: dict[str, object], file: str) -> tuple[str | None, float | None]:
    tr = data.get("transmission")
    if tr is None:
        return None, None
    if not isinstance(tr, dict):
        raise DatasetError(file, "transmission must be a mapping {kind, ratio}")
    kind = tr.get("kind")
    if kind is not None and kind not in ("harmonic_drive", "ball_screw"):
        raise DatasetError(
            file, f"transmission.kind {kind!r} is unknown", "use harmonic_drive or ball_screw"
        )
    if "ratio" in tr:
        return kind, _number(tr["ratio"], file, "transmission.ratio")
    if "lead_m_per_rev" in tr:
        return kind, 2.0 * math.pi / _number(tr["lead_m_per_rev"], file, "transmission.lead")
    return kind, None


def write_run(
    path: Path, time_s: FloatArray, voltage_V: FloatArray, motor_angle_rad: FloatArray
) -> None:
    """Write one run in the format :func:`read_dataset` reads: a CSV with the header
    ``time_s,voltage_V,motor_angle_rad`` and one row per sample (each array shape (T,): s, V,
    rad at the motor)."""
    table = np.column_stack([time_s, voltage_V, motor_angle_rad])
    np.savetxt(
        path,
        table,
        delimiter=",",
        fmt=("%.4f", "%.4f", "%.6f"),
        header=",".join(COLUMNS),
        comments="",
    )


def _read_run(path: Path, quantum_rad: float) -> Run:
    file = str(path)
    if not path.is_file():
        raise DatasetError(file, "missing file (listed in dataset.yaml runs)")
    with path.open(encoding="utf-8") as fh:
        header = fh.readline().strip()
    names = [h.strip() for h in header.split(",")] if header else []
    unknown = [n for n in names if n not in COLUMNS]
    missing = [c for c in COLUMNS if c not in names]
    if unknown or missing or len(names) != len(set(names)):
        parts = []
        if unknown:
            parts.append(f"unknown columns {unknown}")
        if missing:
            parts.append(f"missing columns {missing}")
        if len(names) != len(set(names)):
            parts.append("duplicate columns")
        raise DatasetError(
            file, "; ".join(parts), f"the header must be exactly {','.join(COLUMNS)}"
        )
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise DatasetError(file, f"a row is not {len(COLUMNS)} numbers: {exc}") from exc
    if table.shape[0] < _MIN_SAMPLES or table.shape[1] != len(names):
        raise DatasetError(file, f"needs at least {_MIN_SAMPLES} rows of {len(names)} numbers")
    if not np.all(np.isfinite(table)):
        bad = int(np.argwhere(~np.isfinite(table))[0, 0]) + 2
        raise DatasetError(file, f"non-finite value on line {bad}")
    cols = {n: table[:, k] for k, n in enumerate(names)}
    t = cols["time_s"]
    dts = np.diff(t)
    if np.any(dts <= 0.0):
        line = int(np.argmax(dts <= 0.0)) + 3
        raise DatasetError(file, f"time_s is not strictly increasing (line {line})")
    dt = float(np.median(dts))
    if np.max(np.abs(dts - dt)) > 0.01 * dt + 1e-9:
        line = int(np.argmax(np.abs(dts - dt))) + 3
        raise DatasetError(
            file,
            f"non-uniform sampling near line {line} (step {dts[line - 3]:.6g} s, typical {dt:.6g})",
            "resample the run to a fixed period",
        )
    angle = cols["motor_angle_rad"]
    if float(np.ptp(angle)) < 0.5 * quantum_rad:
        raise DatasetError(
            file,
            f"a run with no motion: motor_angle_rad stays at {angle[0]:.6g} rad",
            "drop the run from dataset.yaml or apply a voltage above the dead band",
        )
    return Run(path.name, path, t.copy(), cols["voltage_V"].copy(), angle.copy())


def read_dataset(folder: str | Path) -> JointDataset:
    """Read and validate a joint-log data set folder.

    Raises:
        DatasetError: a missing file, a malformed ``dataset.yaml`` (missing motor constants,
            no runs), a CSV with unknown/missing columns, non-monotonic or non-uniform time, a
            run with no motion, runs whose period disagrees with ``sample_period_s``, or an
            unknown ``input_hold``.
    """
    path = Path(folder)
    data = _read_manifest(path)
    file = str(path / "dataset.yaml")
    joint = data.get("joint")
    if not isinstance(joint, str) or not joint:
        raise DatasetError(file, "missing 'joint' (the name of the joint tested)")
    motor = _read_motor(data, file)
    kind, ratio = _read_transmission(data, file)
    if "encoder_counts_per_motor_rev" not in data:
        raise DatasetError(file, "missing encoder_counts_per_motor_rev")
    counts = _number(data["encoder_counts_per_motor_rev"], file, "encoder_counts_per_motor_rev")
    runs_list = data.get("runs")
    if not isinstance(runs_list, list) or not runs_list:
        raise DatasetError(file, "missing 'runs' (a list of CSV file names)")
    if not all(isinstance(r, str) for r in runs_list):
        raise DatasetError(file, "'runs' must be a list of CSV file names")
    if len(set(runs_list)) != len(runs_list):
        raise DatasetError(file, "'runs' lists a file twice")
    hold = data.get("input_hold", "zoh")
    if hold not in HOLDS:
        raise DatasetError(
            file,
            f"input_hold {hold!r} is unknown",
            "use zoh (a held voltage, the default) or linear (a sampled continuous signal)",
        )
    quantum = 2.0 * math.pi / counts
    runs = tuple(_read_run(path / name, quantum) for name in runs_list)
    period = data.get("sample_period_s")
    dt = runs[0].dt_s
    if period is not None:
        dt = _number(period, file, "sample_period_s")
    for run in runs:
        if abs(run.dt_s - dt) > 0.01 * dt:
            raise DatasetError(
                str(run.path),
                f"sample period {run.dt_s:.6g} s disagrees with {dt:.6g} s "
                "(dataset.yaml sample_period_s or the first run)",
            )
    return JointDataset(
        path=path,
        joint=joint,
        description=str(data.get("description", "")),
        motor=motor,
        transmission_kind=kind,
        motor_rad_per_joint_unit=ratio,
        encoder_counts_per_rev=counts,
        sample_period_s=dt,
        runs=runs,
        input_hold="linear" if hold == "linear" else "zoh",
    )
