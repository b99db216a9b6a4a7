"""Dataset descriptions: logs from real rigs described apart from their data.

A description is a YAML file (schema: ``planner/ident/dataset.schema.json``, made from the
pydantic models below by :func:`write_schema`; format documented in
``missions/joint_logs/README.md``). It names the joint, what the logged input is (armature
voltage, current, torque or force, with the drive gain that maps it to SI), an optional closed-loop
controller, and the runs: each a CSV or MATLAB ``.mat`` file whose columns (or variables) the user
names and maps to roles (time, input, position on the motor or load side, and optionally the
reference, pulses, measured current or torque). Columns not named are kept and ignored. Units are
per column (SI or the common others: deg, mm, counts, oz-in, …; :mod:`planner.machines.units`).
Paths are relative to the description, so a read-only folder can be described from elsewhere.

Everything is converted at this edge to **joint-side SI**: the coordinate q is the load position
(m for a prismatic joint, rad for a revolute one), the plant input is the force or torque on the
joint (N or N·m) as the drive delivers it, and a motor-side encoder reading is divided by the
transmission (it stays flagged motor-side for the two-body effects).

The older ``dataset.yaml`` format of ``shared/datasets/joint_logs`` (motor constants, a list of
``time_s, voltage_V, motor_angle_rad`` CSV files) is read through :func:`load_logset` too.

Errors (a missing column, a wrong unit, an unreadable file) raise
:class:`planner.errors.DatasetError` naming the file and the field (exit code 2 in the CLI).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from planner.errors import DatasetError
from planner.ident.logs import JointDataset, read_dataset
from planner.machines.units import UNITS, UnitError, to_si
from planner.yamlio import YamlFileError, load_yaml

__all__ = [
    "SCHEMA_PATH",
    "ControllerSpec",
    "DatasetDescription",
    "InputHold",
    "InputSpec",
    "JointSpec",
    "LogRun",
    "LogSet",
    "RunSpec",
    "load_logset",
    "logset_of_dataset",
    "schema_document",
    "write_schema",
]

FloatArray = NDArray[np.float64]

SCHEMA_PATH = Path(__file__).with_name("dataset.schema.json")
_MIN_SAMPLES = 20
ROLES = ("time", "input", "position", "reference", "pulses", "current", "torque")
InputHold = Literal["zoh", "linear"]
"""How the open-loop plant input is reconstructed between samples (:class:`InputSpec`)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TransmissionSpec(_Strict):
    """Motor → joint transmission. ``gear``/``harmonic_drive``: ``ratio`` motor rad per joint
    rad; ``ball_screw``: ``lead_m_per_rev`` (load m per motor turn); ``none``: direct drive."""

    kind: Literal["gear", "harmonic_drive", "ball_screw", "none"] = "none"
    ratio: float | None = Field(default=None, gt=0)
    lead_m_per_rev: float | None = Field(default=None, gt=0)

    @model_validator(mode="after")
    def _needs_its_number(self) -> TransmissionSpec:
        if self.kind in ("gear", "harmonic_drive") and self.ratio is None:
            raise ValueError(f"transmission kind {self.kind} needs ratio (motor rad per joint rad)")
        if self.kind == "ball_screw" and self.lead_m_per_rev is None:
            raise ValueError("transmission kind ball_screw needs lead_m_per_rev")
        return self

    @property
    def motor_rad_per_joint_unit(self) -> float:
        """Motor radians per joint unit (rad or m); 1 for a direct drive."""
        if self.kind == "ball_screw" and self.lead_m_per_rev is not None:
            return 2.0 * math.pi / self.lead_m_per_rev
        return self.ratio if self.ratio is not None else 1.0


class JointSpec(_Strict):
    """The joint tested: its name, revolute or prismatic, and the transmission."""

    name: str = Field(min_length=1)
    kind: Literal["revolute", "prismatic"] = "revolute"
    transmission: TransmissionSpec | Literal["none"] = "none"

    @property
    def gear(self) -> TransmissionSpec:
        """The transmission (``none`` as a direct drive)."""
        return TransmissionSpec() if isinstance(self.transmission, str) else self.transmission


class MotorSpec(_Strict):
    """DC motor constants, SI (needed for a voltage input)."""

    Km_Nm_per_A: float = Field(gt=0)
    Kb_V_s_per_rad: float = Field(gt=0)
    Ra_ohm: float = Field(gt=0)
    J_rotor_kg_m2: float | None = Field(default=None, gt=0)


class InputSpec(_Strict):
    """What the logged input column is.

    - ``voltage``: armature voltage; needs ``motor`` (Km, Kb, Ra): the drive torque is
      Km/Ra·(V − Kb·ω), back-EMF damping included (today's format).
    - ``current``: armature current (``drive_gain`` A per logged unit, default 1) and
      ``Kt_N_m_per_A``: motor torque Kt·i, through the transmission.
    - ``torque`` / ``force``: a torque or force command; ``drive_gain`` with
      ``drive_gain_unit`` (e.g. ``N/V``, ``N*m/V``, ``N/N``) maps the logged unit to the force or
      torque; ``drive_side`` says whether that is at the motor (through the transmission) or
      on the joint. Default: the joint for a force, the motor for a torque on a geared joint.
    - ``saturation``: the drive's limit in logged units (commands beyond it are clipped).
    - ``hold``: how the plant input is reconstructed between samples in open loop. ``zoh``
      (default): held over each sample period — a command from a DAC or a digital drive, which
      holds each value until the next. ``linear``: interpolated linearly between samples — a
      sampled measurement of a continuous signal (a supply's voltage, a measured current).
      A closed loop's input is the controller's held output either way.
    """

    kind: Literal["voltage", "current", "torque", "force"]
    hold: InputHold = "zoh"
    drive_gain: float | None = Field(default=None, gt=0)
    drive_gain_unit: str | None = None
    drive_side: Literal["motor", "joint"] | None = None
    saturation: float | None = Field(default=None, gt=0)
    Kt_N_m_per_A: float | None = Field(default=None, gt=0)
    motor: MotorSpec | None = None

    @model_validator(mode="after")
    def _complete(self) -> InputSpec:
        if self.kind == "voltage" and self.motor is None:
            raise ValueError("a voltage input needs motor: {Km_Nm_per_A, Kb_V_s_per_rad, Ra_ohm}")
        if self.kind == "current" and self.Kt_N_m_per_A is None:
            raise ValueError("a current input needs Kt_N_m_per_A (motor torque per ampere)")
        return self


class ControllerSpec(_Strict):
    """The closed loop the runs were logged in (the controller's output is the logged input).

    ``form: cascade`` (EMPS): u = kv·(kp·(r − q) + ki·∫(r − q) − q̇_est);
    ``form: parallel``: u = kp·(r − q) − kd·q̇_est + ki·∫(r − q). ``speed_estimate`` is the
    controller's own: ``two_sample_average`` (q averaged over two samples, then backward
    difference: EMPS), ``backward_difference``. ``output_limit`` saturates u (logged units).
    Gains act on the position in ``units`` of the position column converted to SI (m or rad at
    the joint unless ``gains_side: motor``). ``law`` is free text kept for the reader.
    """

    kind: Literal["p", "pd", "pid"] = "pd"
    form: Literal["cascade", "parallel"] | None = None
    kp: float = Field(ge=0)
    kv: float | None = Field(default=None, ge=0)
    kd: float | None = Field(default=None, ge=0)
    ki: float = Field(default=0.0, ge=0)
    speed_estimate: Literal["two_sample_average", "backward_difference"] = "backward_difference"
    output_limit: float | None = Field(default=None, gt=0)
    gains_side: Literal["joint", "motor"] = "joint"
    law: str = ""

    @property
    def resolved_form(self) -> str:
        """``cascade`` when kv is given, ``parallel`` otherwise (unless ``form`` says)."""
        if self.form is not None:
            return self.form
        return "cascade" if self.kv is not None else "parallel"


class EncoderSpec(_Strict):
    """Position resolution: counts per motor revolution, or one count in the position unit."""

    counts_per_motor_rev: float | None = Field(default=None, gt=0)
    quantum: float | None = Field(default=None, gt=0)


class RunSpec(_Strict):
    """One run: a file, its columns by role, their units, where the encoder sits.

    ``columns`` maps a role (time, input, position, reference, pulses, current, torque) to the
    file's column or MAT variable name. ``units`` maps a role to its unit (default SI); a
    position in ``counts`` needs ``counts_per_unit`` (counts per m or per rad at the side given).
    ``role`` assigns the run to the fit, selection or test set (``auto``: by content).
    ``hold`` overrides ``input.hold`` for this run (a log that mixes programs clocked on the
    sample grid, held, with a continuous signal sampled, interpolated).
    """

    file: str = Field(min_length=1)
    columns: dict[str, str]
    units: dict[str, str] = Field(default_factory=dict)
    position_side: Literal["motor", "load"] = "load"
    counts_per_unit: float | None = Field(default=None, gt=0)
    role: Literal["auto", "fit", "select", "test"] = "auto"
    name: str | None = None
    hold: InputHold | None = None

    @model_validator(mode="after")
    def _roles(self) -> RunSpec:
        unknown = sorted(set(self.columns) - set(ROLES))
        if unknown:
            raise ValueError(f"unknown column roles {unknown}; known: {list(ROLES)}")
        missing = [r for r in ("time", "input", "position") if r not in self.columns]
        if missing:
            raise ValueError(f"columns needs the roles {missing} (map them to the file's names)")
        bad = sorted(set(self.units) - set(self.columns))
        if bad:
            raise ValueError(f"units given for roles without a column: {bad}")
        return self


class DatasetDescription(_Strict):
    """A description of joint logs (see the module docstring)."""

    joint: JointSpec
    input: InputSpec
    runs: list[RunSpec] = Field(min_length=1)
    controller: ControllerSpec | None = None
    encoder: EncoderSpec | None = None
    nominal_model: dict[str, float] | None = None
    sample_period_s: float | None = Field(default=None, gt=0)
    description: str = ""


def schema_document() -> dict[str, object]:
    """The JSON Schema of a description (committed as ``dataset.schema.json``)."""
    doc = DatasetDescription.model_json_schema()
    doc["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    doc["title"] = "planner joint-log dataset description"
    return doc


def write_schema(path: Path = SCHEMA_PATH) -> None:
    """Write :func:`schema_document` (the tests check the committed file is up to date)."""
    path.write_text(json.dumps(schema_document(), indent=2) + "\n", encoding="utf-8")


# --------------------------------------------------------------------------- loaded data


@dataclass(frozen=True)
class LogRun:
    """One run in joint-side SI, every array shape (n,) in sample order.

    Attributes:
        name: the run's name (file name, or the ``name`` given).
        path: the data file.
        time_s: sample times from the file, s (strictly increasing, uniform).
        input_raw: the logged input in SI of its kind (V, A, N or N·m) before the drive gain.
        force: the plant input it stands for, joint side (N or N·m): drive gain applied;
            for a voltage input the stalled torque Km/Ra·V (back-EMF is the plant's).
        position: measured position, joint side (m or rad) — a motor encoder's reading divided
            by the transmission.
        reference: the reference position, joint side, or None.
        pulses: injected excitation in the logged input's SI unit, or None.
        current_A: measured current, or None.
        torque_meas: measured force/torque on the joint side, or None.
        role: ``auto``, ``fit``, ``select`` or ``test``.
        extra: the columns that were not mapped (kept, not used).
        hold: this run's input between samples (``zoh``, ``linear``), or None: the set's
            (:attr:`LogSet.input_hold`).
    """

    name: str
    path: Path
    time_s: FloatArray
    input_raw: FloatArray
    force: FloatArray
    position: FloatArray
    reference: FloatArray | None
    pulses: FloatArray | None
    current_A: FloatArray | None
    torque_meas: FloatArray | None
    role: str
    extra: dict[str, FloatArray] = field(default_factory=dict)
    hold: InputHold | None = None

    @property
    def dt_s(self) -> float:
        """Sample period, s."""
        return float((self.time_s[-1] - self.time_s[0]) / (self.time_s.size - 1))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.time_s.size)

    def segment(self, a: int, b: int, name: str, role: str) -> LogRun:
        """Samples a..b-1 as a run of its own."""

        def cut(x: FloatArray | None) -> FloatArray | None:
            return None if x is None else x[a:b]

        return LogRun(
            name=name,
            path=self.path,
            time_s=self.time_s[a:b],
            input_raw=self.input_raw[a:b],
            force=self.force[a:b],
            position=self.position[a:b],
            reference=cut(self.reference),
            pulses=cut(self.pulses),
            current_A=cut(self.current_A),
            torque_meas=cut(self.torque_meas),
            role=role,
            extra={k: v[a:b] for k, v in self.extra.items()},
            hold=self.hold,
        )


@dataclass(frozen=True)
class LogSet:
    """A loaded description: the joint, the input's conversion, the controller, the runs.

    Attributes:
        path: the description file (or the old-format ``dataset.yaml``).
        joint: joint name.
        kind: ``revolute`` or ``prismatic``.
        motor_rad_per_joint_unit: transmission, motor rad per joint rad or m.
        input_kind: voltage, current, torque or force.
        input_gain: joint-side force per logged SI input unit (N/V, N·m/A, …).
        input_unit: SI unit of the logged input (V, A, N, N*m).
        back_emf_damping: joint-side damping of a voltage drive, n²·Km·Kb/Ra (0 otherwise).
        saturation: drive limit in the logged input's SI unit, or None.
        controller: the closed loop, or None (open loop).
        position_quantum: one encoder count, joint side (m or rad).
        position_side: ``motor`` or ``load`` (of the first run; runs agree).
        nominal_model: the description's nominal joint model (joint-side SI names), or None.
        runs: the runs.
        legacy: read from the older dataset.yaml format.
        input_hold: the open-loop input between samples, ``zoh`` (held) or ``linear``
            (interpolated): :class:`InputSpec` ``hold``.
    """

    path: Path
    joint: str
    kind: str
    motor_rad_per_joint_unit: float
    input_kind: str
    input_gain: float
    input_unit: str
    back_emf_damping: float
    saturation: float | None
    controller: ControllerSpec | None
    position_quantum: float
    position_side: str
    nominal_model: dict[str, float] | None
    runs: tuple[LogRun, ...]
    motor: MotorSpec | None = None
    legacy: bool = False
    input_hold: InputHold = "zoh"

    @property
    def linear_input(self) -> bool:
        """Whether the open-loop input is interpolated between samples (``input_hold``)."""
        return self.input_hold == "linear"

    def linear_for(self, run: LogRun) -> bool:
        """Whether ``run``'s open-loop input is interpolated (its own ``hold``, else the set's)."""
        return (run.hold or self.input_hold) == "linear"

    @property
    def closed_loop(self) -> bool:
        """Whether the runs can be simulated in closed loop (a controller and references)."""
        return self.controller is not None and all(r.reference is not None for r in self.runs)

    @property
    def force_unit(self) -> str:
        """N for a prismatic joint, N*m for a revolute one."""
        return "N" if self.kind == "prismatic" else "N*m"

    @property
    def position_unit(self) -> str:
        """m or rad."""
        return "m" if self.kind == "prismatic" else "rad"


# --------------------------------------------------------------------------- reading


def _fail_validation(file: str, exc: ValidationError) -> DatasetError:
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err["loc"]) or "(top level)"
    return DatasetError(file, f"{where}: {err['msg']}", "see missions/joint_logs/README.md")


def _read_yaml(path: Path) -> dict[str, object]:
    if not path.is_file():
        raise DatasetError(str(path), "missing file", "give a dataset description (YAML)")
    try:
        # strict: UTF-8 (BOM or not), no duplicate keys, YAML 1.2 numbers ('2e-06' is a number)
        data = load_yaml(path)
    except YamlFileError as exc:
        where = f"{exc.field}: " if exc.field else ""
        raise DatasetError(str(path), f"{where}{exc.problem}", exc.hint) from exc
    if not isinstance(data, dict):
        raise DatasetError(str(path), "must be a mapping at the top level")
    return data


def _si(value: float, unit: str, dimension: str, file: str, where: str) -> float:
    try:
        return to_si(value, unit, dimension)
    except UnitError as exc:
        raise DatasetError(file, f"{where}: {exc}") from exc


def _read_table(path: Path, names: list[str], run_field: str) -> dict[str, FloatArray]:
    """Columns of a CSV (header row, comma/semicolon/tab separated) or variables of a .mat."""
    file = str(path)
    if path.is_dir():
        raise DatasetError(
            file, f"a folder, not a log file ({run_field})", "name a CSV or .mat file"
        )
    if not path.is_file():
        raise DatasetError(
            file, f"missing file ({run_field})", "paths are relative to the description"
        )
    if path.suffix.lower() == ".mat":
        import scipy.io

        try:
            mat = scipy.io.loadmat(str(path))
        except (ValueError, OSError, NotImplementedError) as exc:
            raise DatasetError(file, f"not a readable MATLAB file: {exc}") from exc
        out: dict[str, FloatArray] = {}
        for k, v in mat.items():
            if k.startswith("__"):
                continue
            arr = np.asarray(v)
            if arr.dtype.kind in "iufb" and arr.size >= _MIN_SAMPLES and 1 in arr.shape[:2]:
                out[k] = arr.astype(np.float64).reshape(-1)
        return out
    try:
        with path.open(encoding="utf-8", newline="") as fh:
            head = fh.readline()
            dialect = csv.Sniffer().sniff(head, delimiters=",;\t") if head.strip() else None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DatasetError(file, f"unreadable file: {exc}") from exc
    if dialect is None:
        raise DatasetError(file, "empty file")
    header = [h.strip() for h in next(csv.reader([head], dialect))]
    if len(header) != len(set(header)):
        raise DatasetError(file, "duplicate column names in the header")
    wanted = [k for k, h in enumerate(header) if h in names]
    try:
        table = np.loadtxt(path, delimiter=dialect.delimiter, skiprows=1, ndmin=2, usecols=wanted)
    except ValueError as exc:
        raise DatasetError(file, f"a row of the named columns is not numbers: {exc}") from exc
    out = {header[k]: table[:, j].astype(np.float64) for j, k in enumerate(wanted)}
    # the other columns are kept when they are numbers (a text column is simply left out)
    for k, h in enumerate(header):
        if h in out or not h:
            continue
        try:
            col = np.loadtxt(path, delimiter=dialect.delimiter, skiprows=1, usecols=[k], ndmin=1)
        except ValueError:
            continue
        out[h] = np.asarray(col, dtype=np.float64).reshape(-1)
    return out


def _unit_dimension(role: str, unit: str) -> str:
    return UNITS[unit][0] if unit in UNITS else ""


def _position_si(
    x: FloatArray, unit: str, kind: str, counts_per_unit: float | None, file: str, where: str
) -> FloatArray:
    """A position column in SI of its side (m or rad)."""
    if unit == "counts":
        if counts_per_unit is None:
            raise DatasetError(
                file, f"{where}: unit counts needs counts_per_unit (counts per m or rad)"
            )
        return x / counts_per_unit
    dim = "length" if kind == "prismatic" else "angle"
    if unit in UNITS and UNITS[unit][0] == "angle" and kind == "prismatic":
        dim = "angle"  # a motor-side angle of a screw: converted by the lead below
    return x * _si(1.0, unit, dim, file, where)


@dataclass(frozen=True)
class _PosContext:
    file: str
    where: str
    kind: str
    counts_per_unit: float | None
    side: str
    n_tr: float


def _to_joint(x: FloatArray, unit: str, role: str, c: _PosContext) -> FloatArray:
    """A position column (motor or load side, any length/angle unit or counts) at the joint."""
    where = f"{c.where}.units.{role}"
    if unit not in UNITS and unit != "counts":
        raise DatasetError(c.file, f"{where}: unknown unit {unit!r}")
    si = _position_si(x, unit, c.kind, c.counts_per_unit, c.file, where)
    dim = "counts" if unit == "counts" else UNITS[unit][0]
    if c.kind == "prismatic" and dim == "length":
        return si  # load metres (a motor encoder's reading may be given in load metres)
    if c.side == "motor" or (c.kind == "prismatic" and dim in ("angle", "counts")):
        return si / c.n_tr
    return si


def load_logset(path: str | Path) -> LogSet:
    """Read a dataset description (YAML file), or an old-format data-set folder.

    Raises:
        DatasetError: naming the file and the field at fault.
    """
    p = Path(path)
    if p.is_dir():
        manifest = p / "dataset.yaml"
        if not manifest.is_file():
            raise DatasetError(
                str(p), "no dataset.yaml in this folder", "give the description file"
            )
        data = _read_yaml(manifest)
        if "motor" in data and "input" not in data:
            return _legacy(p)
        p = manifest
    else:
        data = _read_yaml(p)
        if "motor" in data and "input" not in data:
            return _legacy(p.parent)
    file = str(p)
    try:
        desc = DatasetDescription.model_validate(data)
    except ValidationError as exc:
        raise _fail_validation(file, exc) from exc
    return _from_description(desc, p)


def _input_gain(desc: DatasetDescription, file: str) -> tuple[float, str, float]:
    """(joint-side force per logged SI input unit, logged SI unit, back-EMF damping)."""
    inp = desc.input
    n = desc.joint.gear.motor_rad_per_joint_unit
    if inp.kind == "voltage" and inp.motor is not None:
        m = inp.motor
        return (
            n * m.Km_Nm_per_A / m.Ra_ohm,
            "V",
            n * n * m.Km_Nm_per_A * m.Kb_V_s_per_rad / m.Ra_ohm,
        )
    if inp.kind == "current" and inp.Kt_N_m_per_A is not None:
        # drive_gain: amperes per logged unit (A/V for an analog current command, A/A default)
        unit = inp.drive_gain_unit or "A/A"
        if "/" not in unit:
            raise DatasetError(
                file, f"input.drive_gain_unit {unit!r}: write it as OUT/IN, e.g. A/V"
            )
        out_u, in_u = unit.split("/", 1)
        a_per = (inp.drive_gain or 1.0) * _si(1.0, out_u, "current", file, "input.drive_gain_unit")
        if in_u not in UNITS:
            raise DatasetError(file, f"input.drive_gain_unit: unknown input unit {in_u!r}")
        in_dim, in_factor = UNITS[in_u]
        logged = {"voltage": "V", "current": "A"}.get(in_dim, in_u)
        return a_per / in_factor * inp.Kt_N_m_per_A * n, logged, 0.0
    gain = inp.drive_gain if inp.drive_gain is not None else 1.0
    unit = inp.drive_gain_unit or ("N/N" if inp.kind == "force" else "N*m/N*m")
    if "/" not in unit:
        raise DatasetError(file, f"input.drive_gain_unit {unit!r}: write it as OUT/IN, e.g. N/V")
    out_u, in_u = unit.split("/", 1)
    out_dim = "force" if inp.kind == "force" else "torque"
    g = gain * _si(1.0, out_u, out_dim, file, "input.drive_gain_unit")
    if in_u not in UNITS:
        raise DatasetError(file, f"input.drive_gain_unit: unknown input unit {in_u!r}")
    in_dim, in_factor = UNITS[in_u]
    g /= in_factor
    logged = {"voltage": "V", "current": "A", "force": "N", "torque": "N*m"}.get(in_dim, in_u)
    side = inp.drive_side
    joint_dim = "force" if desc.joint.kind == "prismatic" else "torque"
    if side is None:
        side = "joint" if out_dim == joint_dim and (inp.kind == "force" or n == 1.0) else "motor"
    if side == "motor":
        if out_dim != "torque":
            raise DatasetError(file, "input: a motor-side drive gives a torque (N*m/…)")
        g *= n
    elif out_dim != joint_dim:
        raise DatasetError(
            file,
            f"input: a {out_dim} on a {desc.joint.kind} joint",
            "set drive_side: motor for a motor torque through the transmission",
        )
    return g, logged, 0.0


def _from_description(desc: DatasetDescription, path: Path) -> LogSet:
    file = str(path)
    kind = desc.joint.kind
    n_tr = desc.joint.gear.motor_rad_per_joint_unit
    gain, in_unit, b_emf = _input_gain(desc, file)
    runs: list[LogRun] = []
    sides = set()
    quantum: float | None = None
    if desc.encoder is not None and desc.encoder.counts_per_motor_rev is not None:
        quantum = 2.0 * math.pi / desc.encoder.counts_per_motor_rev / n_tr
    names_seen: set[str] = set()
    for k, spec in enumerate(desc.runs):
        where = f"runs[{k}]"
        data_path = (path.parent / spec.file).resolve()
        cols = _read_table(data_path, list(spec.columns.values()), f"{where}.file")
        dfile = str(data_path)
        arrays: dict[str, FloatArray] = {}
        for role, col in spec.columns.items():
            if col not in cols:
                have = sorted(cols)[:12]
                raise DatasetError(
                    dfile,
                    f"{where}.columns.{role}: no column {col!r} in the file",
                    f"the file has {have}",
                )
            arrays[role] = cols[col]
        nrows = arrays["time"].size
        if nrows < _MIN_SAMPLES:
            raise DatasetError(dfile, f"needs at least {_MIN_SAMPLES} samples, has {nrows}")
        for role, arr in arrays.items():
            if arr.size != nrows:
                raise DatasetError(dfile, f"{where}.columns.{role}: length {arr.size} ≠ {nrows}")
            if not np.all(np.isfinite(arr)):
                bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
                raise DatasetError(dfile, f"{where}.columns.{role}: non-finite value at row {bad}")
        units = spec.units
        t = arrays["time"] * _si(1.0, units.get("time", "s"), "time", file, f"{where}.units.time")
        dts = np.diff(t)
        if np.any(dts <= 0.0):
            raise DatasetError(
                dfile,
                f"{where}: time is not strictly increasing (row {int(np.argmax(dts <= 0)) + 1})",
            )
        dt = float(np.median(dts))
        if np.max(np.abs(dts - dt)) > 0.05 * dt + 1e-9:
            raise DatasetError(
                dfile,
                f"{where}: non-uniform sampling (step "
                f"{float(dts[np.argmax(np.abs(dts - dt))]):.6g} s, typical {dt:.6g})",
                "resample the run to a fixed period",
            )
        if desc.sample_period_s is not None and abs(dt - desc.sample_period_s) > 0.02 * dt:
            raise DatasetError(dfile, f"{where}: sample period {dt:.6g} s ≠ sample_period_s")
        # input
        u_unit = units.get("input", in_unit)
        u_dim = _unit_dimension("input", u_unit)
        want = UNITS[in_unit][0]
        if u_dim != want:
            raise DatasetError(
                file,
                f"{where}.units.input: {u_unit!r} is not a {want} unit "
                f"(input kind {desc.input.kind})",
            )
        u = arrays["input"] * UNITS[u_unit][1]
        pos_unit = units.get("position", "m" if kind == "prismatic" else "rad")
        ctx = _PosContext(file, where, kind, spec.counts_per_unit, spec.position_side, n_tr)

        q = _to_joint(arrays["position"], pos_unit, "position", ctx)
        ref = None
        if "reference" in arrays:
            ref = _to_joint(arrays["reference"], units.get("reference", pos_unit), "reference", ctx)
        pulses = None
        if "pulses" in arrays:
            p_unit = units.get("pulses", in_unit)
            if p_unit not in UNITS:
                raise DatasetError(file, f"{where}.units.pulses: unknown unit {p_unit!r}")
            p_dim, p_f = UNITS[p_unit]
            pulses = arrays["pulses"] * p_f
            if p_dim != want:  # a force/torque: back to input units through the gain
                pulses = pulses / gain
        cur = None
        if "current" in arrays:
            cur = arrays["current"] * _si(
                1.0, units.get("current", "A"), "current", file, f"{where}.units.current"
            )
        tq = None
        if "torque" in arrays:
            t_unit = units.get("torque", "N" if kind == "prismatic" else "N*m")
            t_dim = UNITS.get(t_unit, ("", 1.0))[0]
            if t_dim not in ("force", "torque"):
                raise DatasetError(
                    file, f"{where}.units.torque: {t_unit!r} is not a force or torque"
                )
            tq = arrays["torque"] * UNITS[t_unit][1]
        if spec.counts_per_unit is not None and quantum is None:
            quantum = 1.0 / spec.counts_per_unit / (n_tr if spec.position_side == "motor" else 1.0)
        mapped = set(spec.columns.values())
        extra = {k2: v for k2, v in cols.items() if k2 not in mapped and v.size == nrows}
        name = spec.name or Path(spec.file).name
        if name in names_seen:
            name = f"{name}#{k}"
        names_seen.add(name)
        sides.add(spec.position_side)
        runs.append(
            LogRun(
                name=name,
                path=data_path,
                time_s=t,
                input_raw=u,
                force=gain * u,
                position=q,
                reference=ref,
                pulses=pulses,
                current_A=cur,
                torque_meas=tq,
                role=spec.role,
                extra=extra,
                hold=spec.hold,
            )
        )
    if len(sides) > 1:
        raise DatasetError(file, "runs: every run must read the position on the same side")
    if quantum is None:
        quantum = _quantum_from_data(runs)
    sat = desc.input.saturation
    if desc.controller is not None and desc.controller.output_limit is not None and sat is None:
        sat = desc.controller.output_limit
    return LogSet(
        path=path,
        joint=desc.joint.name,
        kind=kind,
        motor_rad_per_joint_unit=n_tr,
        input_kind=desc.input.kind,
        input_gain=gain,
        input_unit=in_unit,
        back_emf_damping=b_emf,
        saturation=sat,
        controller=desc.controller,
        position_quantum=quantum,
        position_side=sides.pop(),
        nominal_model=desc.nominal_model,
        runs=tuple(runs),
        motor=desc.input.motor,
        input_hold=desc.input.hold,
    )


def _quantum_from_data(runs: list[LogRun]) -> float:
    """The smallest step between distinct logged positions (the encoder count), or a small
    fraction of the travel when the positions are not on a grid."""
    steps = []
    for r in runs:
        d = np.diff(np.unique(r.position))
        d = d[d > 0]
        if d.size:
            steps.append(float(np.percentile(d, 5)))
    if not steps:
        return 1e-9
    return max(min(steps), 1e-15)


def _legacy(folder: Path) -> LogSet:
    """The older joint-log format read as a description (voltage input, motor encoder)."""
    return logset_of_dataset(read_dataset(folder))


def logset_of_dataset(ds: JointDataset) -> LogSet:
    """An old-format data set (:class:`planner.ident.logs.JointDataset`) as a description: an
    armature-voltage input, the motor encoder, joint-side SI (the motor angle divided by the
    transmission), every run's role ``auto``; the input's reconstruction between samples is the
    data set's ``input_hold`` (default ``zoh``: :class:`planner.ident.logs.JointDataset`)."""
    n = ds.motor_rad_per_joint_unit or 1.0
    m = ds.motor
    runs = tuple(
        LogRun(
            name=r.name,
            path=r.path,
            time_s=r.time_s,
            input_raw=r.voltage_V,
            force=n * m.Km_Nm_per_A / m.Ra_ohm * r.voltage_V,
            position=r.motor_angle_rad / n,
            reference=None,
            pulses=None,
            current_A=None,
            torque_meas=None,
            role="auto",
        )
        for r in ds.runs
    )
    return LogSet(
        path=ds.manifest,
        joint=ds.joint,
        kind="prismatic" if ds.transmission_kind == "ball_screw" else "revolute",
        motor_rad_per_joint_unit=n,
        input_kind="voltage",
        input_gain=n * m.Km_Nm_per_A / m.Ra_ohm,
        input_unit="V",
        back_emf_damping=n * n * m.Km_Nm_per_A * m.Kb_V_s_per_rad / m.Ra_ohm,
        saturation=None,
        controller=None,
        position_quantum=ds.angle_quantum_rad / n,
        position_side="motor",
        nominal_model=None,
        runs=runs,
        motor=MotorSpec(
            Km_Nm_per_A=m.Km_Nm_per_A,
            Kb_V_s_per_rad=m.Kb_V_s_per_rad,
            Ra_ohm=m.Ra_ohm,
            J_rotor_kg_m2=m.J_rotor_kg_m2,
        ),
        legacy=True,
        input_hold=ds.input_hold,
    )
