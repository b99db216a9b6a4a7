"""The result types of the old-format discrepancy API (:func:`planner.ident.diagnose_dataset`).

The workflow itself is :func:`planner.ident.verdict.diagnose_logset`; these types give its answer
in the arm model's motor-side units (:class:`planner.sim.joint.JointParams`) and the effect names
of :mod:`planner.ident.effects`, for the arm-model checks and the corrected model file.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydantic import JsonValue

from planner.ident.chapter7 import Chapter7Result
from planner.sim.joint import JointParams

__all__ = ["CandidateResult", "DiscrepancyResult", "RegimeStat"]

NOMINAL_NAMES = (
    "inertia_kg_m2",
    "coulomb_pos_Nm",
    "coulomb_neg_Nm",
    "viscous_pos_Nm_s_per_rad",
    "viscous_neg_Nm_s_per_rad",
    "stiction_Nm",
    "gravity_torque_Nm",
)
"""The nominal parameters of a motor-side joint model, as the JSON lists them."""


@dataclass(frozen=True)
class RegimeStat:
    """How much of the nominal model's velocity residual falls in one regime.

    Attributes:
        regime: ``low_speed_reversal``, ``steady_speed`` or ``transient_after_step``.
        share_of_samples: fraction of all samples in the regime.
        share_of_residual: fraction of the squared velocity residual in the regime.
        rms_velocity_residual_rad_per_s: RMS velocity residual in the regime, rad/s.
    """

    regime: str
    share_of_samples: float
    share_of_residual: float
    rms_velocity_residual_rad_per_s: float


@dataclass(frozen=True)
class CandidateResult:
    """One candidate's refit, judged on the held-out runs.

    Attributes:
        name: effect name.
        n_params: parameters it adds.
        held_out_gap: the gap metric on the held-out runs, rad.
        fit_gap: the same metric on the fitted runs, rad.
        score: ln(held_out_gap / nominal held_out_gap) + 0.05·n_params (lower is better).
        diagnosis_rank: its place in the diagnosis ranking (1 = most suspected).
        parameters: the effect's fitted SI parameters.
        params: the whole refitted joint model.
    """

    name: str
    n_params: int
    held_out_gap: float
    fit_gap: float
    score: float
    diagnosis_rank: int
    parameters: dict[str, float]
    params: JointParams


@dataclass(frozen=True)
class DiscrepancyResult:
    """The workflow's answer for one data set (see the module docstring).

    Attributes:
        dataset: the data-set folder.
        joint: the joint tested.
        missing_effect: the named effect, or ``none``.
        gap_metric: what the gaps measure.
        gap_before, gap_after: held-out gap of the nominal and of the corrected model, rad.
        nominal: the fitted nominal model.
        corrected: the corrected model (the nominal one when the answer is ``none``).
        candidates: every candidate's result, best score first.
        ranking: candidate names as the diagnosis ranked them, most suspected first.
        indicators: the diagnosis figures behind the ranking.
        regimes: the nominal residual by regime.
        fit_runs, held_out_runs: which runs were fitted and which held out.
        chapter7: the chapter-7 table that started the fit (None if it could not be made).
        elapsed_s: wall time of the diagnosis, s.
    """

    dataset: str
    joint: str
    missing_effect: str
    gap_metric: str
    gap_before: float
    gap_after: float
    nominal: JointParams
    corrected: JointParams
    candidates: tuple[CandidateResult, ...]
    ranking: tuple[str, ...]
    indicators: dict[str, float]
    regimes: tuple[RegimeStat, ...]
    fit_runs: tuple[str, ...]
    held_out_runs: tuple[str, ...]
    chapter7: Chapter7Result | None
    elapsed_s: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def parameters(self) -> dict[str, JsonValue]:
        """Fitted parameters of the corrected model: nominal (SI) and the effect's."""
        p = self.corrected
        out: dict[str, JsonValue] = {k: getattr(p, k) for k in NOMINAL_NAMES}
        out["effect"] = {k: {name: x for name, x in v.items()} for k, v in p.effects.items()}
        return out

    def to_json(self) -> dict[str, object]:
        """The ``planner discrepancy --json`` document."""
        nominal = {k: getattr(self.nominal, k) for k in NOMINAL_NAMES}
        return {
            "dataset": self.dataset,
            "joint": self.joint,
            "missing_effect": self.missing_effect,
            "gap_metric": self.gap_metric,
            "gap_before": self.gap_before,
            "gap_after": self.gap_after,
            "gap_ratio": self.gap_after / self.gap_before if self.gap_before > 0 else None,
            "parameters": self.parameters,
            "nominal_parameters": nominal,
            "candidates": [
                {
                    "name": c.name,
                    "n_params": c.n_params,
                    "held_out_gap": c.held_out_gap,
                    "fit_gap": c.fit_gap,
                    "score": c.score,
                    "diagnosis_rank": c.diagnosis_rank,
                    "parameters": c.parameters,
                }
                for c in self.candidates
            ],
            "diagnosis": {
                "ranking": list(self.ranking),
                "indicators": self.indicators,
                "regimes": [vars(r) for r in self.regimes],
            },
            "fit_runs": list(self.fit_runs),
            "held_out_runs": list(self.held_out_runs),
            "chapter7": None if self.chapter7 is None else self.chapter7.to_json(),
            "selection": (
                "planner.ident.verdict: candidates refitted on the fit runs, scored on the fit "
                "and select runs (ln(gap / nominal gap) + 0.05 per added parameter), confirmed "
                "on the test runs; none only when the nominal test gap is at the noise floor"
            ),
            "elapsed_s": self.elapsed_s,
            "notes": list(self.notes),
        }
