"""``planner discrepancy`` on held-out logs from a simulator that is not the project's.

Three data sets of the sweep (``benchmarks/discrepancy_heldout.py`` runs all of them): a clean
one (``none``), backlash seen by a motor encoder under a voltage drive, and Stribeck friction
under a current drive in closed loop. They are generated here from the physics
(``tests/heldout``) with a seed fixed before the tool was ever run on them (the issue's number);
the tool reads only the description and the run files, the judgement reads the truth.

A case the tool still gets wrong is marked as a known miss (XFAIL, with the reason), never
skipped: the test keeps running it and reports XPASS once the tool is fixed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from heldout.cases import CASE_TABLE, draw_cases
from heldout.evaluate import REQUIRED_KEYS, Outcome, judge, run_discrepancy
from heldout.generate import write_case

SEED = 12
# the checkout whose planner is run (default this one; set it to test a branch under review)
REPO = Path(os.environ.get("HELDOUT_PLANNER_REPO", Path(__file__).resolve().parents[1]))
CI_CASES = {
    "none": 0,  # forearm, voltage, open loop
    "backlash": 13,  # forearm, voltage, open loop, motor-side encoder
    "stribeck_current_closed_loop": 4,  # upper arm, current drive, PD loop
}


@pytest.fixture(scope="module")
def heldout_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("heldout")
    for case in draw_cases(SEED, sorted(CI_CASES.values())):
        write_case(case, out, SEED)
    return out


def test_ci_cases_are_the_ones_named() -> None:
    assert CASE_TABLE[CI_CASES["none"]][0] == "none"
    assert CASE_TABLE[CI_CASES["backlash"]][0] == "backlash"
    assert CASE_TABLE[CI_CASES["stribeck_current_closed_loop"]][:4] == (
        "stribeck",
        "upper_arm",
        "current",
        True,
    )


# Known misses of the tool, kept visible (reported as XFAIL, and as XPASS once fixed) rather than
# skipped or tuned away (benchmarks/discrepancy_heldout.py lists the other cases and seeds).
# Backlash seen by a motor encoder under a voltage drive: the dead zone is found (play 0.0031 rad
# against the true 0.0034, the mass split and the friction split near the truth), but the joint
# refit of the nominal part beside it overfits the fit runs, and the test gap rises (1.0e-3 ->
# 1.5e-3 rad), so the verdict is `unexplained`; the same effect on the nominal fit's own terms
# would remove 75 % of it. (Named, gap / 3, before an even friction split joined its starts,
# which the current-drive backlash case needs.)
# (backlash, case 13, was one until the select runs chose among a candidate's fits: in-sample,
# the fit whose refitted nominal part overfits the fit runs always looked better)
KNOWN_MISSES: dict[str, str] = {}


@pytest.mark.parametrize(
    "label",
    [
        pytest.param(k, marks=pytest.mark.xfail(reason=KNOWN_MISSES[k], strict=False))
        if k in KNOWN_MISSES
        else k
        for k in sorted(CI_CASES)
    ],
)
def test_discrepancy_names_the_hidden_effect(label: str, heldout_dir: Path, tmp_path: Path) -> None:
    (case,) = draw_cases(SEED, [CI_CASES[label]])
    desc = heldout_dir / "sets" / case.name / "description.yaml"
    truth = json.loads((heldout_dir / "truth" / f"{case.name}.json").read_text(encoding="utf-8"))
    outcome = run_discrepancy(desc, tmp_path / "result.json", REPO)
    assert outcome.returncode == 0, f"{case.name}: planner discrepancy failed: {outcome.stderr}"
    assert outcome.result is not None
    missing = [k for k in REQUIRED_KEYS if k not in outcome.result]
    assert not missing, f"{case.name}: JSON lacks {missing}"
    verdict = judge(truth, outcome)
    assert verdict.ok, f"{case.name}: {verdict.reason}"


def _outcome(**res: object) -> Outcome:
    base: dict[str, object] = {
        "missing_effect": "backlash",
        "verdict": "backlash",
        "noise_floor": 0.01,
        "gap_before": 0.4,
        "gap_after": 0.1,
        "test_runs": ["a"],
        "per_run": [],
    }
    base.update(res)
    return Outcome(0, base, "", 1.0)


def test_the_judgement_can_fail() -> None:
    """The judge itself: each acceptance clause rejects what it should."""
    truth = {"effect": "backlash", "accepted": ["backlash"]}
    assert judge(truth, _outcome()).ok
    assert not judge(truth, _outcome(missing_effect="stribeck")).ok
    assert not judge(truth, _outcome(gap_after=0.25)).ok  # removed only 37 % of the gap
    assert not judge(truth, _outcome(missing_effect="unexplained")).ok
    clean = {"effect": "none", "accepted": ["none"]}
    assert judge(clean, _outcome(missing_effect="none", gap_before=0.015, gap_after=0.015)).ok
    # the report: none with the gap far above the floor
    assert not judge(clean, _outcome(missing_effect="none", gap_before=0.36, noise_floor=0.007)).ok
    assert not judge(truth, Outcome(2, None, "error: a run with no motion", 1.0)).ok
    partial = _outcome()
    assert partial.result is not None
    del partial.result["per_run"]
    assert not judge(truth, partial).ok
