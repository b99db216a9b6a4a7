"""The noise floor of the discrepancy verdict (issue 12): what a complete model scores here.

The gap the nominal model itself scores on logs it generated under the measured noise — encoder
quantisation at a random sub-count offset, the logged input's white noise (from its
sample-to-sample differences), in closed loop the drive's unlogged noise
(:func:`_drive_noise_std`) — and the spread between repeated runs when the logs hold repeats. It
is a distribution (:class:`NoiseFloor`): :data:`FLOOR_REPLICATES` parametric-bootstrap
replicates (new noise on the fit runs, the nominal fitted again by the caller's procedure, new
noise on the test runs), and the verdict's bound is their :data:`FLOOR_LEVEL` prediction bound,
at least :data:`FLOOR_MARGIN` × their median.

The synthetic runs stand for a real rig, not for our evaluator (:func:`_synthetic`): simulated
finer than the evaluator (:data:`_RIG_SUBSTEPS`, a continuous rig; measured against an
independent RK4 rig, tests/test_ident_noise_floor_rig.py). A synthetic run starts where the
evaluator starts the real one (its first position, its start speed, the first output's
excitation: :func:`planner.ident.evaluation._prepare`), and is prepared again by the same
function, so that the floor holds the start estimate's own error, like for like. That start
speed was a zero-phase filter's at the run's edge, off by 3–14 % on runs recorded mid-motion;
the loop's answer to it was most of a complete model's gap there, which the floor did not hold.
It is now a one-sided polynomial fit, within 0.5 % (tests/test_ident_start.py).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.errors import DatasetError
from planner.ident.description import LogRun, LogSet
from planner.ident.evaluation import _Evaluator, _prepare, _Prepared, _speed
from planner.ident.plant import PlantParams, simulate_plant

__all__ = ["FLOOR_LEVEL", "FLOOR_MARGIN", "FLOOR_REPLICATES", "NoiseFloor", "noise_floor"]

FloatArray = NDArray[np.float64]

FLOOR_LEVEL = 0.95
"""``none`` only when the nominal test gap is at most the one-sided prediction bound at this level
of the noise floor's distribution: a complete model is called ``unexplained`` by chance in one
data set of twenty, while a gap above the bound is, at that confidence, not noise (the
conventional 5 % test level; ``unexplained`` sends the user looking further, a wrong ``none``
would hide a missing effect, so the level is not raised further)."""
FLOOR_MARGIN = 1.5
"""The bound is at least this multiple of the floor's median (assumed, the rule before the floor
had replicates): the replicates redraw the noise the floor models, not the bias of that model
(a drive noise read from the lower quartile of a spectrum, a real nominal fit ending in another
local minimum than the replicates' refits, which start from the model that made them), which
in closed loop, where eight replicates of long runs barely differ, would otherwise decide
alone. Measured (after the evaluator's start was fixed, which had been the largest such
bias): on 27 clean or ``none``-accepted held-out sets of the dev seeds, a complete model's gap
was 0.50–1.36 × the floor's median on 26 of them (8080/08, an input offset, at 1.98 ×: its
nominal fit misses), while the replicates' own 95 % prediction bound was as low as 1.03–1.19 ×
in closed loop (log sd 0.01–0.07); the bound alone would have called 5 of those 26 something
other than ``none`` (5150/02, 5150/08, 6174/06, 202/06, 3141/08), while no effect set lay
between the two bounds (the least named was at 4.4 ×). So a margin is still needed; 1.5 is not
fitted to those sets."""
FLOOR_REPLICATES = 8
"""Parametric-bootstrap replicates of the floor, each a noise draw and a refit (a refit costs one
nominal output-error fit; eight keep a data set within its time budget and, with the Student t
quantile, bound the floor's spread honestly)."""
_RIG_SUBSTEPS = 16
"""A synthetic run stands for a continuous-time rig: it is simulated with this many times the
substeps the evaluator uses, so that the floor holds the kernel's own discretisation error (at
stops and stick-slip transitions, and in the loop's answer to each encoder count), which no
model simulated at the evaluator's step can beat. Measured against an independent RK4 rig
(tests/heldout/sim.py, 0.1 ms steps) on a clean EMPS-like closed-loop set, true parameters, the
same drive-noise draw: the force gap after the start transient was 0.181 N (noise-free) there;
our rig at 2, 4, 8, 16 × gave 0.132, 0.157, 0.176, 0.181 N (the semi-implicit Euler error is
first order in the step), so 16 × is where it has converged to a percent or two; 4 × left the
floor 15 % low."""


# --------------------------------------------------------------------------- noise floor


def _white_noise_std(x: FloatArray) -> float:
    """Standard deviation of white noise on a smooth signal: from second differences (robust:
    median absolute deviation), which a signal smooth at the sample rate hardly touches."""
    if x.size < 10:
        return 0.0
    d2 = np.diff(x, 2)
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return 1.4826 * mad / math.sqrt(6.0)


def _repeat_spread(ls: LogSet, ev: _Evaluator, preps: tuple[_Prepared, ...]) -> float | None:
    """RMS difference of the metric's target between runs with the same input (repeats)."""
    spreads = []
    for i, a in enumerate(preps):
        for b in preps[i + 1 :]:
            if a.run.n != b.run.n:
                continue
            ua = a.run.reference if ev.loop is not None else a.run.force
            ub = b.run.reference if ev.loop is not None else b.run.force
            if ua is None or ub is None:
                continue
            scale = max(float(np.std(ua)), 1e-30)
            if float(np.sqrt(np.mean((ua - ub) ** 2))) < 0.02 * scale:
                ta = a.target - a.target[0] if ev.loop is None else a.target
                tb = b.target - b.target[0] if ev.loop is None else b.target
                spreads.append(float(np.sqrt(np.mean((ta - tb) ** 2))) / math.sqrt(2.0))
    return float(np.median(spreads)) if spreads else None


def _synthetic(
    ls: LogSet,
    ev: _Evaluator,
    model: PlantParams,
    pr: _Prepared,
    rng: np.random.Generator,
    sigma_u: float,
    sigma_drive: float = 0.0,
    rig_substeps: int = 1,
) -> LogRun:
    """A run as ``model`` would have logged it: the encoder at a random sub-count offset, the
    logged input with its white noise (open loop) or the loop's own output (closed loop; with
    ``sigma_drive`` > 0 the drive acts on that output plus a white noise of this standard
    deviation, logged input units, which the log does not hold). The run is simulated with
    ``rig_substeps`` times the model's own substeps (a continuous rig: the floor's replicates
    hold the kernel's discretisation error)."""
    run = pr.run
    q = ls.position_quantum
    if ev.loop is not None:
        assert run.reference is not None
        ext = pr.excitation if pr.excitation is not None else np.zeros(run.n)
        noise = rng.normal(0.0, sigma_drive, run.n) if sigma_drive > 0 else np.zeros(run.n)
        sim = simulate_plant(
            model,
            run.dt_s,
            reference=run.reference,
            excitation=ext + noise,
            loop=dataclasses.replace(ev.loop, quantum=q),
            q0=float(pr.q0s[0]) + rng.uniform(0, q),
            v0=float(pr.v0s[0]),
            sensor_on_motor=ev.sensor_on_motor,
            substeps=rig_substeps * model.substeps(run.dt_s),
        )
        u = sim.force_cmd / ls.input_gain
        if sigma_drive > 0:
            # the log holds the controller's output without the drive's noise (where the
            # output sits at its limit, the limit)
            lim = ev.loop.output_limit
            inside = np.abs(u) < lim if lim > 0 else np.ones(run.n, dtype=bool)
            u = np.where(inside, u - noise, u)
            if lim > 0:
                u = np.clip(u, -lim, lim)
        return dataclasses.replace(
            run,
            force=u * ls.input_gain,
            input_raw=u,
            position=np.floor(sim.position / q + 0.5) * q,
        )
    sim = simulate_plant(
        model,
        run.dt_s,
        force_cmd=run.force,
        q0=float(pr.q0s[0]),
        v0=float(pr.v0s[0]),
        sensor_on_motor=ev.sensor_on_motor,
        substeps=rig_substeps * model.substeps(run.dt_s),
        linear_input=ls.linear_for(run),  # the input between samples as the evaluator has it
    )
    off = rng.uniform(0.0, q)
    noisy_u = run.input_raw + rng.normal(0.0, sigma_u, run.n) if sigma_u > 0 else run.input_raw
    return dataclasses.replace(
        run,
        input_raw=noisy_u,
        force=noisy_u * ls.input_gain,
        position=np.floor((sim.position + off) / q) * q,
    )


_SUSTAINED_SPEED = 0.1
"""A stretch counts as sustained motion while the measured speed keeps one sign and stays above
this fraction of the run's peak speed (assumed: well clear of the reversals and stops, where
friction switches; a tenth keeps the cruise and most of each acceleration of a move)."""


def _sustained_motion(speed: FloatArray, nper: int) -> list[int]:
    """Starts of windows of ``nper`` samples (half-overlapping, as Welch's) in which ``speed``
    (shape (n,), any unit) keeps one sign and stays above :data:`_SUSTAINED_SPEED` × its peak."""
    peak = float(np.max(np.abs(speed))) if speed.size else 0.0
    if peak <= 0.0 or speed.size < nper:
        return []
    sense = np.where(
        speed > _SUSTAINED_SPEED * peak, 1, np.where(speed < -_SUSTAINED_SPEED * peak, -1, 0)
    )
    starts: list[int] = []
    k = 0
    step = max(1, nper // 16)
    while k + nper <= speed.size:
        s = int(sense[k])
        if s != 0 and bool(np.all(sense[k : k + nper] == s)):
            starts.append(k)
            k += nper // 2
        else:
            k += step
    return starts


def _drive_noise_std(
    ls: LogSet,
    ev: _Evaluator,
    model: PlantParams,
    preps: tuple[_Prepared, ...],
    rng: np.random.Generator,
    cutoff_hz: float,
    resolution: float,
    resamples: int = 0,
) -> tuple[float, tuple[float, ...]]:
    """The white noise a closed loop's drive adds to the logged output (logged input units),
    and ``resamples`` estimates of it from the bands resampled with replacement (a bootstrap of
    the estimator: its spread is the floor's largest uncertainty in closed loop).

    The log holds the controller's output, not what the drive did with it: a noise there moves
    the joint, and the loop answers it in its output within its bandwidth, where any missing
    effect shows too. The two differ in their spectra: the noise's answer is broad and flat
    where the loop passes it, an effect's error concentrates where the motion and the effect
    put it. So the metric's error spectrum (Welch, pooled over the runs) is compared band by
    band with what the model alone gives under the encoder's quantisation and with what a known
    drive noise adds to that; the noise level is the lower quartile of the bands' ratios (an
    effect only adds power, in some bands), 0 when the data show no excess.

    Only stretches of sustained motion in one sense are compared (:func:`_sustained_motion`):
    there friction is a constant plus a viscous term and the loop answers both the noise and a
    missing smooth force linearly, through the same transfer, so that the spectra separate them.
    At reversals and stops friction switches sense or holds the joint, and a model that misses
    an effect switches at other instants than the rig: its error there is broadband and was
    taken for noise (a speed-dependent viscous friction read as a drive noise 50× the true one,
    which raised the floor above a clear effect's gap)."""
    from scipy.signal import welch

    lim = ev.loop.output_limit if ev.loop is not None and ev.loop.output_limit > 0 else None
    scale = lim if lim is not None else max(float(np.std(pr.run.input_raw)) for pr in preps)
    sigma0 = 0.01 * scale
    dt = preps[0].run.dt_s
    # bands a sixteenth of the metric's band wide: an effect's error follows the motion and
    # falls off with frequency inside the band, the noise's answer does not
    nper = int(2 ** math.ceil(math.log2(max(16.0 / (cutoff_hz * dt), 64.0))))
    longest = max(pr.run.n for pr in preps)
    while nper > 64 and 2 * nper > longest:
        nper //= 2
    usable = [pr for pr in preps if pr.run.n >= 2 * nper and pr.run.dt_s == dt]
    # the stretches of sustained motion in one sense, where the loop is linear (module note
    # below); the whole runs only when the logs hold none
    stretches = {id(pr): _sustained_motion(_speed(pr.run, cutoff_hz), nper) for pr in usable}
    whole = not any(stretches.values())
    window = np.hanning(nper)
    acc: dict[str, FloatArray] = {}
    weight = 0
    for pr in usable:
        starts = stretches[id(pr)]
        if not whole and not starts:
            continue
        e_real = ev.predict(model, pr) - pr.target
        spectra = {"real": e_real}
        for key, sd in (("quant", 0.0), ("unit", sigma0)):
            synth = _synthetic(ls, ev, model, pr, rng, 0.0, sd, _RIG_SUBSTEPS)
            sp = _prepare(ls, synth, cutoff_hz, resolution, 10**9)
            spectra[key] = ev.predict(model, sp) - sp.target
        for key, e in spectra.items():
            if whole:
                _, p = welch(e, fs=1.0 / dt, nperseg=nper)
                acc[key] = acc.get(key, 0.0) + pr.run.n * np.asarray(p, dtype=np.float64)
                continue
            for a in starts:
                x = e[a : a + nper] - float(np.mean(e[a : a + nper]))
                p = np.abs(np.fft.rfft(x * window)) ** 2
                acc[key] = acc.get(key, 0.0) + np.asarray(p, dtype=np.float64)
        weight += pr.run.n
    if not weight:
        return 0.0, (0.0,) * resamples
    freq = np.fft.rfftfreq(nper, dt)
    unit = acc["unit"] - acc["quant"]
    band = (freq > 0) & (freq <= cutoff_hz) & (unit > 0.1 * float(np.max(unit)))
    if band.sum() < 4:
        return 0.0, (0.0,) * resamples
    ratio = (acc["real"][band] - acc["quant"][band]) / unit[band]

    def level(r: FloatArray) -> float:
        return sigma0 * math.sqrt(max(float(np.percentile(r, 25)), 0.0))

    again = tuple(level(ratio[rng.integers(0, ratio.size, ratio.size)]) for _ in range(resamples))
    return level(ratio), again


@dataclass(frozen=True)
class NoiseFloor:
    """The noise floor as a distribution, and the bound the verdict compares the gap with.

    Attributes:
        floor: the median of ``replicates`` (the gap a complete model typically scores here).
        bound: the one-sided :data:`FLOOR_LEVEL` prediction bound of one more replicate (log-normal,
            Student t on the replicates' log spread), at least :data:`FLOOR_MARGIN` × ``floor``;
            ``none`` only when the test gap is ≤ it.
        level: :data:`FLOOR_LEVEL`.
        log_sd: sample standard deviation of ln(replicate gap).
        replicates: the parametric-bootstrap gaps, each from its own noise draw and refit.
        parts: the floor's parts (see :func:`noise_floor`).
    """

    floor: float
    bound: float
    level: float
    log_sd: float
    replicates: tuple[float, ...]
    parts: dict[str, float]


def _prediction_bound(gaps: list[float], level: float) -> tuple[float, float, float]:
    """(median, upper prediction bound at ``level``, log sd) of positive replicate gaps.

    The nominal test gap of the real logs is one more draw of the same distribution when the
    model is complete; a gap is a root mean square, near log-normal, so the bound is
    exp(mean ln g + t(level, n−1)·sd ln g·√(1 + 1/n)), which holds the uncertainty of the spread
    estimated from few replicates."""
    from scipy.stats import t as student_t

    g = np.asarray([x for x in gaps if x > 0], dtype=np.float64)
    if g.size == 0:
        return 0.0, 0.0, 0.0
    med = float(np.median(g))
    if g.size < 2:
        return med, med, 0.0
    lg = np.log(g)
    sd = float(np.std(lg, ddof=1))
    tq = float(student_t.ppf(level, g.size - 1))
    return med, float(np.exp(np.mean(lg) + tq * sd * math.sqrt(1.0 + 1.0 / g.size))), sd


def noise_floor(
    ls: LogSet,
    ev: _Evaluator,
    model: PlantParams,
    preps: tuple[_Prepared, ...],
    cutoff_hz: float,
    resolution: float,
    seed: int = 12,
    draws: int = 2,
    refit: tuple[tuple[_Prepared, ...], Callable[[tuple[LogRun, ...]], PlantParams]] | None = None,
    noise_models: tuple[PlantParams, ...] = (),
    replicates: int = FLOOR_REPLICATES,
    level: float = FLOOR_LEVEL,
) -> NoiseFloor:
    """The gap a complete model would score on these runs, as a distribution (module docstring).

    Closed loop: the drive's unlogged noise (:func:`_drive_noise_std`) is estimated with
    ``model`` and each of ``noise_models`` (the best candidates), the least kept, and the
    synthetic runs carry it; each bootstrap replicate carries its own draw of that level (the
    estimator's band bootstrap), so that the bound holds the estimate's uncertainty.

    With ``refit`` = (fit runs, fitting procedure), each of ``replicates`` parametric-bootstrap
    replicates draws new synthetic fit runs made by ``model``, refits them by the same procedure
    and scores the refitted model on new synthetic test runs: what a complete structure fitted
    on this much data scores, estimation error and test noise both drawn again. Without it the
    replicates are Monte Carlo draws with the parameters known. The floor is their median, the
    bound their ``level`` prediction bound (:func:`_prediction_bound`); a spread between
    repeated runs, when the logs hold repeats, raises both (the bound by the same ratio).

    ``parts``: ``quantisation_and_input_noise`` (the mean of ``draws`` Monte Carlo draws,
    parameters known), ``with_refit`` (the replicates' median), ``input_noise_std``,
    ``drive_noise_std`` (closed loop), ``position_quantum``, ``repeat_spread`` when repeats exist.
    """
    rng = np.random.default_rng(seed)
    q = ls.position_quantum
    sigma_u = float(np.median([_white_noise_std(pr.run.input_raw) for pr in preps]))
    sigma_d = 0.0
    sigma_reps: tuple[float, ...] = (0.0,) * replicates
    if ev.loop is not None:
        sigma_u = 0.0  # the logged input is the controller's own output: computed, not measured
        # estimated on the fit and select runs: a property of the rig, measured apart from the
        # runs the verdict is judged on
        pool = refit[0] if refit is not None else preps
        # each model's excess over its own noise-free answer is the drive noise plus what the
        # model misses (only ever more power): the least of them bounds the noise best
        sigma_d, sigma_reps = min(
            (
                _drive_noise_std(ls, ev, m, pool, rng, cutoff_hz, resolution, replicates)
                for m in (model, *noise_models)
            ),
            key=lambda t: t[0],
        )

    def synth_test(sd: float = sigma_d) -> tuple[_Prepared, ...]:
        return tuple(
            _prepare(
                ls,
                _synthetic(ls, ev, model, pr, rng, sigma_u, sd, _RIG_SUBSTEPS),
                cutoff_hz,
                resolution,
                10**9,
            )
            for pr in preps
        )

    mc_gaps = [ev.gap(model, synth_test()) for _ in range(max(draws, 1 if refit else replicates))]
    mc = float(np.mean(mc_gaps))
    parts = {"quantisation_and_input_noise": mc, "input_noise_std": sigma_u, "position_quantum": q}
    if ev.loop is not None:
        parts["drive_noise_std"] = sigma_d
    reps = mc_gaps
    if refit is not None:
        fit_preps, procedure = refit
        reps = []
        # each replicate draws the drive noise's level from its estimator's bootstrap too
        for sd in sigma_reps:
            synth_fit = tuple(
                _synthetic(ls, ev, model, pr, rng, sigma_u, sd, _RIG_SUBSTEPS) for pr in fit_preps
            )
            test = synth_test(sd)
            try:
                again = procedure(synth_fit)
            except DatasetError:
                again = model
            reps.append(ev.gap(again, test))
    floor, bound, log_sd = _prediction_bound(reps, level)
    bound = max(bound, FLOOR_MARGIN * floor)
    if refit is not None:
        parts["with_refit"] = floor
    spread = _repeat_spread(ls, ev, preps)
    if spread is not None:
        parts["repeat_spread"] = spread
        if spread > floor:
            bound *= spread / max(floor, 1e-300)
            floor = spread
    return NoiseFloor(floor, bound, level, log_sd, tuple(reps), parts)
