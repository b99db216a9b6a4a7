"""Case functions for tests/test_batch_*.py: the closed-form drilling case with a failure mode or a
delay, so the batch mechanics (errors, dead workers, interruption) are tested on real numbers."""

from __future__ import annotations

import os
import signal
import time

from planner.batch.cases import CaseOutcome, auger_drill_case
from planner.batch.study import Case, CaseParam

_DRILL = dict(auger_drill_case.case_params)  # type: ignore[attr-defined]
_EXTRA = {
    "fail_above_Nm": CaseParam("torque", 1e9, "raise for a soil torque above this"),
    "kill_above_Nm": CaseParam("torque", 1e9, "SIGKILL the worker for a soil torque above this"),
    "delay_s": CaseParam("time", 0.0, "sleep before computing (a slow case)"),
}


def _drill(case: Case) -> CaseOutcome:
    return auger_drill_case(case)


def drill_or_fail(case: Case) -> CaseOutcome:
    """The drilling case; raises ValueError above ``fail_above_Nm``, kills its own process above
    ``kill_above_Nm``, after sleeping ``delay_s``."""
    torque = float(case.param("soil_torque_Nm", _DRILL["soil_torque_Nm"]))
    time.sleep(float(case.param("delay_s", _EXTRA["delay_s"])))
    if torque > float(case.param("kill_above_Nm", _EXTRA["kill_above_Nm"])):
        os.kill(os.getpid(), signal.SIGKILL)
    if torque > float(case.param("fail_above_Nm", _EXTRA["fail_above_Nm"])):
        raise ValueError(f"refusing soil torque {torque:.3f} N·m")
    return _drill(case)


drill_or_fail.case_params = {**_DRILL, **_EXTRA}  # type: ignore[attr-defined]
