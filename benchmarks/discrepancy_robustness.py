"""Robustness of the discrepancy diagnosis over random data sets (not the test seeds).

For each hidden effect (and none) × each trailer-arm joint, ``--cases`` seeded random data sets
are drawn by :func:`planner.ident.example.draw_case` — motor constants and friction within ±25 %
of table 7.1, the load inertia and TR·G of a random locked configuration and payload from
pinocchio, effect parameters from physical ranges kept only when the effect moves the predicted
motor angle by ≥ 8× the quantisation/voltage-noise floor (:func:`effect_detectability`) — and
written in the joint-log format (steps at 25–100 % of V_top in both senses, triangle, chirp,
random steps; voltage noise 10–40 mV; encoder 400 counts/rev). Each is diagnosed as
``planner discrepancy`` does (nominal start: ``trailer_arm``'s joint), and the script prints

- the confusion matrix (rows: hidden effect, columns: answer),
- the detection rate per effect (and per joint),
- the held-out gap ratio gap_after/gap_before of the correct answers (median, worst),
- the diagnosis time per data set, and its ratio to one nominal simulation of the data set.

``gravity`` is not drawn for the shoulder (a vertical screw: a slope leaves its load constant).
Usage: ``python benchmarks/discrepancy_robustness.py [--cases N] [--seed S] [--joints ...]
[--effects ...] [--json OUT] [--verbose] [--known-hard]``. Seeds S, S+1, … S+N−1 for every
cell. ``--known-hard`` runs instead the cases listed in :data:`KNOWN_HARD` (cases the test suite
used to carry as expected failures, and misses of earlier sweeps), one line each.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InputError
from planner.ident import read_dataset
from planner.ident.discrepancy import diagnose_dataset, simulate_run
from planner.ident.effects import EFFECT_NAMES
from planner.ident.example import TRAILER_JOINTS, draw_case, write_case
from planner.machines import load_arm
from planner.sim.joint import JointParams

SHORT_RUNS = {"step_run_s": 1.0, "long_run_s": 2.5}
KNOWN_HARD: tuple[tuple[str, str, int, dict[str, float]], ...] = (
    # (joint, effect, seed, draw_case lengths): former strict-xfail cases of the test suite
    ("forearm", "stribeck", 11, SHORT_RUNS),
    ("upper_arm", "backlash", 12, SHORT_RUNS),
    ("upper_arm", "gravity", 12, SHORT_RUNS),
    # misses of development sweeps (full-length runs); the first two are fixed
    ("shoulder", "stribeck", 5000, {}),
    ("upper_arm", "backlash", 5000, {}),
    # a 10° slope load 2.7× the friction: TR·G, stiction and the Coulomb asymmetry trade off
    # on the fitted runs (the fit matches them as well as the truth) and the held-out small
    # negative step shows the difference
    ("upper_arm", "gravity", 5000, {}),
)
"""Cases kept out of the test suite because they were missed at some point; reported here."""


@dataclass(frozen=True)
class Outcome:
    joint: str
    truth: str
    seed: int
    answer: str
    gap_before: float
    gap_after: float
    detectability: float
    elapsed_s: float
    baseline_s: float
    candidates: dict[str, float]
    true_parameters: dict[str, float]
    fitted_parameters: dict[str, float]


def run_case(
    joint: str,
    effect: str | None,
    seed: int,
    tmp: Path,
    lengths: dict[str, float] | None = None,
) -> Outcome | None:
    """Draw, write and diagnose one case (None when the case cannot be drawn); ``lengths``:
    the run lengths passed to :func:`draw_case` (default: the joint-log format's)."""
    try:
        case = draw_case(joint, effect, seed, **(lengths or {}))
    except InputError:
        return None
    folder = tmp / f"{joint}_{effect or 'none'}_{seed}"
    write_case(case, folder)
    ds = read_dataset(folder)
    model = JointParams.from_arm(load_arm("trailer_arm"), ds.joint)
    t0 = time.perf_counter()
    for run in ds.runs:
        simulate_run(model, run)
    baseline = time.perf_counter() - t0
    res = diagnose_dataset(ds, model)
    name = effect or "none"
    fitted = {}
    for c in res.candidates:
        if c.name == name:
            fitted = dict(c.parameters)
    return Outcome(
        joint=joint,
        truth=name,
        seed=seed,
        answer=res.missing_effect,
        gap_before=res.gap_before,
        gap_after=res.gap_after,
        detectability=case.detectability,
        elapsed_s=res.elapsed_s,
        baseline_s=baseline,
        candidates={c.name: c.score for c in res.candidates},
        true_parameters=dict(case.effect_parameters),
        fitted_parameters=fitted,
    )


def _print_report(outcomes: list[Outcome]) -> None:
    if not outcomes:
        print("no data sets were drawn")
        return
    names = list(EFFECT_NAMES)
    short = {n: n[:9] for n in names}
    print("\nconfusion matrix (rows: hidden effect, columns: answer)")
    print(f"{'':20s}" + "".join(f"{short[n]:>10s}" for n in names) + f"{'rate':>8s}")
    for truth in names:
        row = [o for o in outcomes if o.truth == truth]
        if not row:
            continue
        counts = [sum(o.answer == a for o in row) for a in names]
        rate = counts[names.index(truth)] / len(row)
        print(f"{truth:20s}" + "".join(f"{c:10d}" for c in counts) + f"{100 * rate:7.0f}%")
    total = sum(o.answer == o.truth for o in outcomes)
    print(f"overall: {total}/{len(outcomes)} correct ({100 * total / max(len(outcomes), 1):.0f} %)")
    print("\ndetection rate by joint")
    joints = sorted({o.joint for o in outcomes}, key=TRAILER_JOINTS.index)
    print(f"{'':20s}" + "".join(f"{j:>11s}" for j in joints))
    for truth in names:
        cells = []
        for j in joints:
            row = [o for o in outcomes if o.truth == truth and o.joint == j]
            ok = sum(o.answer == truth for o in row)
            cells.append(f"{ok}/{len(row)}" if row else "-")
        if any(c != "-" for c in cells):
            print(f"{truth:20s}" + "".join(f"{c:>11s}" for c in cells))
    good = [o for o in outcomes if o.answer == o.truth and o.truth != "none"]
    if good:
        ratios = np.array([o.gap_after / o.gap_before for o in good])
        halved = float(np.mean(ratios <= 0.5))
        print(
            f"\nheld-out gap ratio after/before (correct detections, {len(good)}): median "
            f"{np.median(ratios):.3f}, worst {np.max(ratios):.3f}; halved in {100 * halved:.0f} %"
        )
    t = np.array([o.elapsed_s for o in outcomes])
    base = np.array([o.baseline_s for o in outcomes])
    print(
        f"time per data set: median {np.median(t):.1f} s, max {np.max(t):.1f} s "
        f"(= {np.median(t / base):,.0f} × one nominal simulation of the data set); "
        "measured on a shared machine"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", type=int, default=5, help="random cases per cell (default 5)")
    ap.add_argument("--seed", type=int, default=1000, help="first seed (default 1000)")
    ap.add_argument("--joints", nargs="*", default=list(TRAILER_JOINTS))
    ap.add_argument("--effects", nargs="*", default=list(EFFECT_NAMES))
    ap.add_argument("--json", type=Path, default=None, help="write every outcome here")
    ap.add_argument("--verbose", action="store_true", help="one line per case")
    ap.add_argument("--known-hard", action="store_true", help="run the KNOWN_HARD cases only")
    args = ap.parse_args(argv)
    outcomes: list[Outcome] = []
    t_all = time.perf_counter()
    if args.known_hard:
        plan = [(j, e, s, dict(lengths)) for j, e, s, lengths in KNOWN_HARD]
    else:
        plan = [
            (joint, name, args.seed + k, {})
            for joint in args.joints
            for name in args.effects
            for k in range(args.cases)
        ]
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for joint, name, seed, lengths in plan:
            effect = None if name == "none" else name
            out = run_case(joint, effect, seed, tmp, lengths)
            if out is None:
                continue
            outcomes.append(out)
            if args.verbose or args.known_hard:
                mark = "ok " if out.answer == out.truth else "BAD"
                ratio = out.gap_after / out.gap_before if out.gap_before > 0 else 1.0
                print(
                    f"{mark} {joint:9s} {out.truth:19s} seed {out.seed:6d} → "
                    f"{out.answer:19s} gap {out.gap_before:.4f} → {out.gap_after:.4f} "
                    f"(×{ratio:.2f}) det {out.detectability:6.1f} {out.elapsed_s:5.1f} s  "
                    + " ".join(f"{c[:5]}{s:+.2f}" for c, s in out.candidates.items()),
                    flush=True,
                )
    _print_report(outcomes)
    print(f"total wall time {time.perf_counter() - t_all:.0f} s for {len(outcomes)} data sets")
    if args.json is not None:
        args.json.write_text(json.dumps([o.__dict__ for o in outcomes], indent=1), "utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
