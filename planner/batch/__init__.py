"""Batch feasibility studies: sweeps over mission and machine values, run in a local process pool
or on a Dask cluster, results in a parquet table that survives interruptions, and a summary page.

Stages: :mod:`~planner.batch.study` (the study file, its cases and their ids; read and checked
by :mod:`~planner.batch.loading`) →
:mod:`~planner.batch.runner` (workers) → :mod:`~planner.batch.store` (``results.parquet``) →
:mod:`~planner.batch.summary` (``summary.html``). Case functions are in
:mod:`~planner.batch.cases`; building a case's mission in :mod:`~planner.batch.missions`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from planner.lazy import lazy_attributes

if TYPE_CHECKING:
    from planner.batch.cases import CaseOutcome, auger_drill_case, drill_steady, mission_case
    from planner.batch.loading import load_study
    from planner.batch.runner import StudyInterrupted, StudyRun, default_workers, run_study
    from planner.batch.store import ResultStore, StudyChangedError, read_results
    from planner.batch.study import (
        Case,
        CaseParam,
        Study,
        StudyError,
        case_id_for,
        expand_cases,
        study_hash,
        study_json_schema,
    )
    from planner.batch.summary import write_summary

# Imported on first use: a worker process needs the study and runner modules only, not pandas
# or matplotlib (which the store and the summary bring).
_WHERE = {
    "CaseOutcome": "cases",
    "auger_drill_case": "cases",
    "drill_steady": "cases",
    "mission_case": "cases",
    "StudyInterrupted": "runner",
    "StudyRun": "runner",
    "default_workers": "runner",
    "run_study": "runner",
    "ResultStore": "store",
    "StudyChangedError": "store",
    "read_results": "store",
    "Case": "study",
    "CaseParam": "study",
    "Study": "study",
    "StudyError": "study",
    "case_id_for": "study",
    "expand_cases": "study",
    "load_study": "loading",
    "study_hash": "study",
    "study_json_schema": "study",
    "write_summary": "summary",
}


__getattr__ = lazy_attributes(__name__, _WHERE)


__all__ = [
    "Case",
    "CaseOutcome",
    "CaseParam",
    "ResultStore",
    "Study",
    "StudyChangedError",
    "StudyError",
    "StudyInterrupted",
    "StudyRun",
    "auger_drill_case",
    "case_id_for",
    "default_workers",
    "drill_steady",
    "expand_cases",
    "load_study",
    "mission_case",
    "read_results",
    "run_study",
    "study_hash",
    "study_json_schema",
    "write_summary",
]
