"""Staged diagnosis: the baseline's modulus first, then each candidate's one parameter on a few values.

Why staged: the filter (analysis.py) samples every model's whole box in every batch, so its
cost is models × samples × iterations × tests × packings (708 simulations for three curves
at 2 × 8 samples × 2 iterations). Here the modulus costs almost nothing: at fixed
dimensionless groups (strain, σ_a/E_c, the rate groups) a contact law homogeneous of
degree one in E_c gives σ ∝ E_c, so a simulated curve at E_ref stands for every modulus
c·E_ref. Gravity and the seating stress (fixed in Pa) break that slightly; stage 1 measures
how much (``modulus_scaling_error``) by re-running at the scaled modulus. Where strength sets
the curve (a biaxial cell past its first points) the modulus hardly moves it: stage 1 measures
each test's modulus exponent β from two moduli (``modulus_exponents``), the curves are scaled
by c^β, and the scale is fitted where β says the modulus acts.

1. Baseline: every test on the common packings at E_ref (the box's geometric middle); the
   best scale c₁ gives E₁ = c₁ E_ref; a second batch at E₁ gives the anchor curves and the
   refitted E* = c₂ E₁.
2. Candidates: each candidate's added parameter θ on ``points`` values (more on the side a
   detected residual pattern points to, see :data:`STEERS`), all at E₁; θ's null value is
   the baseline's own anchor batch (nested candidates reuse it). Each packing's curve is
   interpolated over θ (monotone cubic, :class:`scipy.interpolate.PchipInterpolator`: no
   overshoot between few points), and for every θ on a fine grid the modulus is refitted
   by its least-squares scale: a 1-D emulator with the modulus free.
3. Refinement: one simulation per candidate at its emulated best θ, added to its emulator.
4. Verification: every model's best (θ, c·E₁) re-run on fresh packings, common to all
   models; the selection (analysis.justification) uses these errors only.

Intervals (90 %): a profile likelihood over the emulator (modulus refitted at each θ) with
the residual variance at the best fit, Δχ² = n_eff (e² − e²_min)/e²_min ≤ 2.71 (n_eff the
independent points of correlated residuals), combined in quadrature with the packing noise:
each calibration packing's own best fit θ_p scatters by s_p, so the mean over n packings
carries s_p/√n and the measured specimen, ``measured_packings`` specimens' worth, carries
s_p/√m of its own; the half-width adds t s_p √(1/n + 1/m), t Student's 95th percentile at
n − 1 degrees of freedom (2.35 for 4 packings: s_p is itself estimated from the n fits, and
the normal's 1.645 would undercover). Log-sampled parameters (and the modulus) get their
interval in log space.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from .analysis import (
    FAILED_ERROR,
    MIN_DELTA_BIC,
    MIN_HELDOUT_GAIN,
    TRAIN_STRAIN_FRACTION,
    _bic,
    _combine,
    _effective_points,
    _patterns,
    _split,
    _unloading_patterns,
    curves_summary,
    justification,
    packing_noise,
    relative_error,
    tests_summary,
)
from .candidates import CANDIDATES, Dimension, Model, candidate_space, tie
from .limits import simulated_to, strain_reach
from .measured import MeasuredSet, MeasuredTest
from .options import DiagnosisOptions

__all__ = ["run_staged", "STEERS", "profile_interval", "CHI2_90"]

CHI2_90 = 2.705543454095404  # χ²(1) at 90 %: the square of the normal's 95th percentile 1.645
GRID = 401  # emulator evaluations over a candidate's unit interval
STRESS_PARAMETERS = ("adhesion", "bond_tensile_strength")
"""Added parameters that are stresses: scaling the curve by c scales them with the modulus
(the bonds' strength with their modulus, tied to the contacts': candidates.TIES)."""

STEERS: dict[str, tuple[str, str]] = {
    "power_law_stiffness": ("stiffening_at_large_strain", "above"),
    "viscoelastic_contact": ("rate_dependence_between_tests", "above"),
}
"""Candidate → (residual pattern, side of its null): a detected pattern puts two more of the
candidate's values on that side and keeps its calibration off the null (the power law's
stiffening seen at +17-21 % per test while a search over the whole box ended at m = 1.0)."""

NULL_MARGIN = 0.05  # a steered search stays this far (unit coordinate) from the null
BETA_STEP = 0.3
"""Two baseline batches at moduli this far apart in log (a factor 1.35) measure each test's
modulus exponent β: the chaos of one packing's curve past a peak (±5-15 % between runs 10 %
apart in E_c, same packing, biaxial cell) would swamp a smaller step."""
BETA_TOLERANCE = 0.2
"""A test whose β is this close to 1 keeps β = 1: a candidate's final curves are within
RECENTER of their run's modulus (|ln c| ≤ 0.05), where β = 1 then errs by at most 0.2·0.05 =
1 % of the rise, under the data's 2-3 % noise (the oedometric cell, linear law: β = 0.89 ±
0.012; the scaling's error for a 10 % step, 0.65 %, says as much)."""
RECENTER = 0.05
"""A candidate whose fitted modulus is more than this (in log) from E₁ runs its values again there:
scaling by c^β is measured on the baseline's curves only, and a parameter's own effect may
depend on the modulus (adhesion data made at 5 kPa, σ_a 15 Pa, fitted at 7.6 kPa scaled to
4.7 kPa: the emulator's best was 25 Pa when this counted β̄ ln c, 0.01 there)."""
SETTLED = 0.01
"""A switch's refinement that moves its fitted modulus by less than this (in log) is not repeated:
it has no parameter of its own to refine, and the next run would be at the same modulus."""


def _is_switch(name: str) -> bool:
    """A candidate that switches a law (stiffness law, large-deformation law) and adds no parameter."""
    return CANDIDATES[name][1] is None


def scaled(cv: np.ndarray | None, c: float, x) -> np.ndarray | None:
    """A curve at c times its modulus: scaled about the stress it starts at, off + c^β (σ − off).

    A law homogeneous of degree one in E_c gives σ ∝ E_c only with nothing else in Pa; the
    confining or seating stress a test starts at is fixed whatever the modulus. Scaling
    about it: measured in a 128-disc oedometric cell at 50 Pa, a 10 % modulus step was
    predicted within 0.65 % (linear law) and 2.1 % (power law m = 1.6), against 3.1 % and
    3.7 % for the plain scaling c σ. Where strength sets the curve (a biaxial cell at 20-60 Pa,
    E_c/p ~ 100, 4 packings: a 10 % step moved the mean curve by 2-4 % RMS, much of it one
    packing's chaos past the peak, and the scaling's prediction was 6-8 % off, worse than
    none) the rise follows c^β with the test's measured β (:func:`modulus_exponents`).
    """
    if cv is None:
        return None
    off = x.offset
    return off + c**x.beta * (cv - off)


def unscaled(cv: np.ndarray, c: float, x) -> np.ndarray:
    """The inverse of :func:`scaled`: a curve run at c·E back to E."""
    off = x.offset
    return off + (cv - off) / c**x.beta


def mean_exponent(tests) -> float:
    """The tests' mean modulus exponent β̄ (weighted by the measured rise², over the training
    points): a scale c moves the curves by about β̄·ln c in log."""
    num = den = 0.0
    for x in tests:
        q2 = (x.test.stress[x.train] - x.offset) ** 2
        beta = np.broadcast_to(np.asarray(x.beta, float), x.train.shape)[x.train]
        num += float(q2 @ beta)
        den += float(q2.sum())
    return num / den if den > 0 else 1.0


def modulus_exponents(low: list[np.ndarray], high: list[np.ndarray], k: float, tests) -> list[dict]:
    """Per test, how its curve follows the modulus, from the same packings run at E and k·E.

    First the test as a whole: packing p's β_p = ln R_p / ln k, R_p = Σ q_lo q_hi / Σ q_lo² the
    least-squares ratio of its rises above the offset (q = σ − off) over the test's points;
    if their mean is within Student's t (n − 1 degrees of freedom) × s/√n or
    :data:`BETA_TOLERANCE` of 1, β = 1 (the law's homogeneity). Otherwise β per point,
    ln(q̄_hi/q̄_lo)/ln k of the mean curves (a three-point running mean, clipped to [0, 1]):
    in a biaxial cell the first points rise
    with the modulus (β ~ 0.6 at strain 0.005) and the strength past them does not (β ~ 0),
    so the modulus is fitted where it acts.
    """
    out = []
    for lo, hi, x in zip(low, high, tests):
        bs = []
        for a, b in zip(lo, hi):
            ok = np.isfinite(a) & np.isfinite(b)  # simulated curves only: a held-out test's too
            if not ok.any():
                continue
            qa, qb = a[ok] - x.offset, b[ok] - x.offset
            den = float(qa @ qa)
            r = float(qa @ qb) / den if den > 0 else 0.0
            if r > 0:
                bs.append(math.log(r) / math.log(k))
        whole = float(np.mean(bs)) if bs else float("nan")
        hw = packing_quantile(len(bs)) * float(np.std(bs, ddof=1)) / math.sqrt(len(bs)) if len(bs) > 1 else math.inf
        if not math.isfinite(whole) or abs(whole - 1.0) <= max(hw, BETA_TOLERANCE):
            out.append({"test": x.test.id, "measured": whole, "half_width_90": hw, "packings": len(bs), "beta": 1.0})
            continue
        ql = np.nanmean(lo, axis=0) - x.offset
        qh = np.nanmean(hi, axis=0) - x.offset
        good = (ql > 0.05 * np.nanmax(ql)) & (qh > 0)
        beta = np.full(len(ql), np.nan)
        beta[good] = np.log(qh[good] / ql[good]) / math.log(k)
        idx = np.flatnonzero(good)
        if len(idx) == 0:
            beta[:] = min(max(whole, 0.0), 1.0)
        else:
            beta = np.interp(np.arange(len(beta)), idx, beta[idx])  # gaps from their neighbours
            if len(beta) >= 3:
                beta = np.convolve(np.pad(beta, 1, mode="edge"), np.ones(3) / 3.0, mode="valid")
        out.append(
            {
                "test": x.test.id,
                "measured": whole,
                "half_width_90": hw,
                "packings": len(bs),
                "beta": np.clip(beta, 0.0, 1.0),
            }
        )
    return out


def _scale_data(curves: list[np.ndarray | None], tests, mask_name: str = "train") -> tuple[list, float, int]:
    """(items (s', m', Σm², β) per test with a curve, failed, n_tests): Σ_t e_t(c)² = Σ Σ_i (c^β_i s'_i − m'_i)²/Σm² + failed.

    e_t² = Σ(C s' − m')²/Σm² over the test's masked points (relative_error squared), with s'
    and m' the simulated and measured stress less the test's offset; a failed or short curve
    on a test charges FAILED_ERROR² to it (a constant, ``failed``).
    """
    items = []
    failed = 0.0
    n = 0
    for cv, x in zip(curves, tests):
        mask = getattr(x, mask_name)
        if not mask.any():
            continue
        n += 1
        m = x.test.stress[mask]
        mm = float(m @ m) or 1.0
        if cv is None or not np.all(np.isfinite(cv[mask])):
            failed += FAILED_ERROR**2
            continue
        beta = np.broadcast_to(np.asarray(x.beta, float), mask.shape)[mask]
        items.append((cv[mask] - x.offset, m - x.offset, mm, beta))
    return items, failed, n


def _sum_e2(items: list, failed: float, c, weighted: bool = False) -> np.ndarray:
    """Σ_t e_t² at each scale in ``c`` (items from :func:`_scale_data`); ``weighted``: each point's
    square weighted by its β (what the scale is fitted on, :func:`best_scale`)."""
    c = np.atleast_1d(np.asarray(c, float))
    tot = np.full(c.shape, failed)
    for s, m1, mm, beta in items:
        C = c[:, None] ** beta[None, :]
        r2 = (C * s - m1) ** 2
        tot += np.sum(r2 * beta[None, :] if weighted else r2, axis=1) / mm
    return tot


def best_scale(curves, tests, low: float = 0.0, high: float = math.inf) -> tuple[float, float]:
    """Least-squares scale c of the curves on the training points (clipped to [low, high]) and the error of c·curves.

    At β = 1 everywhere the error is quadratic in c (closed form). Otherwise c is fitted where
    the curves follow the modulus, each point's square weighted by its β (the initial rise, as
    a laboratory reads a modulus off the initial slope): a point that the modulus does not move
    (a biaxial cell's strength) would otherwise pull the modulus to the box's edge to make up
    for a strength the model lacks (measured: 29 kPa for rolling-resistance data made at
    5 kPa), and every later simulation would run there. It is minimised over ln c (a grid of
    1/200 of the range, a 20 times finer one about its best point, then a parabola through
    the best three points); the error returned is the plain one, over every point.
    """
    items, failed, n = _scale_data(curves, tests)
    if n == 0:
        return 1.0, float("nan")
    if all(np.all(it[3] == 1.0) for it in items):
        a = sum(float(s @ s) / mm for s, _, mm, _ in items)
        b = sum(float(s @ m1) / mm for s, m1, mm, _ in items)
        c = b / a if a > 0 and b > 0 else 1.0
    else:
        lo = math.log(low) if low > 0 else math.log(1e-3)
        hi = math.log(high) if math.isfinite(high) else math.log(1e3)
        lg = np.linspace(lo, hi, 201)
        for _ in range(2):  # the grid, then a 20 times finer one over the best point's neighbours
            e2 = _sum_e2(items, failed, np.exp(lg), weighted=True)
            i = int(np.argmin(e2))
            c = math.exp(lg[i])
            if 0 < i < len(lg) - 1:
                y0, y1, y2 = e2[i - 1], e2[i], e2[i + 1]
                den = y0 - 2 * y1 + y2
                if den > 0:
                    c = math.exp(lg[i] + 0.5 * (y0 - y2) / den * (lg[1] - lg[0]))
            lg = np.linspace(lg[max(i - 1, 0)], lg[min(i + 1, len(lg) - 1)], 41)
    c = min(max(c, low), high)
    return c, math.sqrt(max(float(_sum_e2(items, failed, c)[0]), 0.0) / n)


def _error_at(curves, tests, c: float, mask: str) -> float:
    return _combine([relative_error(scaled(cv, c, x), x.test.stress, getattr(x, mask)) for cv, x in zip(curves, tests)])


def _within(tests, reach: float) -> list:
    """The tests with their fit and held-out masks cut to strain ≤ ``reach`` (what a model of that reach can follow)."""
    out = []
    for x in tests:
        inside = x.test.strain <= reach * (1 + 1e-9)
        out.append(replace(x, train=x.train & inside, held=x.held & inside))
    return out


def _cut(tests, curves, reach: float) -> tuple[list, list]:
    """Tests and curves cut to their points at strain ≤ ``reach`` (for the residual patterns)."""
    ts, cs = [], []
    for x, cv in zip(tests, curves):
        k = int(np.count_nonzero(x.test.strain <= reach * (1 + 1e-9)))
        t = MeasuredTest(x.test.id, x.test.strain[:k], x.test.stress[:k], x.test.path[:k], dict(x.test.conditions))
        ts.append(replace(x, test=t, train=x.train[:k], held=x.held[:k]))
        cs.append(None if cv is None else cv[:k])
    return ts, cs


def profile_interval(values: np.ndarray, e2: np.ndarray, n_eff: float, model_error: float = 0.0) -> tuple[float, float]:
    """The values whose Δχ² = n_eff (e² − e²_min)/e²_min is at most χ²(1, 90 %), or whose e² is
    within the emulator's own error² of e²_min: their [min, max].

    ``model_error``: the emulator's relative RMS error where a simulation checked it (its
    prediction at the refinement against the run there). A curve that may be off by that
    much cannot tell apart values whose errors differ by less (Pythagoras: an offset δ beside
    the residual adds δ² to e²); along a valley of the error (the modulus against a power
    law's exponent) that is most of the interval.
    """
    ok = np.isfinite(e2)
    if not ok.any():
        return float("nan"), float("nan")
    e2min = max(float(np.min(e2[ok])), 1e-12)
    d = model_error if math.isfinite(model_error) else 0.0
    inside = ok & ((n_eff * (e2 - e2min) / e2min <= CHI2_90) | (e2 - e2min <= d * d))
    return float(np.min(values[inside])), float(np.max(values[inside]))


def packing_quantile(n: int) -> float:
    """Student's t at n − 1 degrees of freedom, two-sided 90 % (2.353 at n = 4; → 1.645 as n grows)."""
    from scipy.stats import t

    return float(t.ppf(0.95, n - 1))


def combine_interval(best: float, prof: tuple[float, float], spread: float, n: int, m: float, log: bool) -> list[float]:
    """90 % interval: the profile's each side in quadrature with the packing noise t·spread·√(1/n + 1/m).

    ``spread``: standard deviation of the per-packing best fits (in log space if ``log``), from
    ``n`` fits; t is Student's two-sided 90 % quantile at n − 1 degrees of freedom.
    """
    t = (lambda v: math.log(v)) if log else (lambda v: v)
    inv = (lambda v: math.exp(v)) if log else (lambda v: v)
    pack = packing_quantile(n) * spread * math.sqrt(1.0 / n + 1.0 / m) if math.isfinite(spread) and n > 1 else 0.0
    c = t(best)
    lo = c - math.hypot(c - t(prof[0]), pack) if math.isfinite(prof[0]) else float("nan")
    hi = c + math.hypot(t(prof[1]) - c, pack) if math.isfinite(prof[1]) else float("nan")
    return [inv(lo), inv(hi)]


class _Runner:
    """The simulator with a count of simulations and particle-steps, and progress over a planned total."""

    def __init__(self, sim, planned: int, progress):
        self.sim, self.planned, self.progress = sim, max(planned, 1), progress
        self.done = 0
        self.batches: list[dict] = []

    def __call__(self, jobs, stage: str):
        t0 = time.perf_counter()
        ps0 = getattr(self.sim, "particle_steps", 0)
        sims0 = getattr(self.sim, "simulations", 0)

        def report(frac, msg=""):
            if self.progress:
                f = (self.done + frac * len(jobs)) / self.planned
                self.progress(min(f, 0.999), f"{stage}: {len(jobs)} simulations")

        report(0.0)
        runs = self.sim(jobs, report)
        self.done += len(jobs)
        self.planned = max(self.planned, self.done)
        self.batches.append(
            {
                "stage": stage,
                "simulations": len(jobs),
                "simulations_run": getattr(self.sim, "simulations", sims0 + len(jobs)) - sims0,
                "particle_steps": getattr(self.sim, "particle_steps", 0) - ps0,
                "wall_time_s": time.perf_counter() - t0,
            }
        )
        return runs


def _per_packing(runs, k: int, tests, n_seeds: int) -> tuple[list[np.ndarray], int]:
    """Per test, the (n_seeds, n_points) curves at the measured strains (nan where a run failed or ended)."""
    out = []
    for x in tests:
        rows = []
        for r in runs[k : k + n_seeds]:
            if r is None or len(r[0]) < 2:
                rows.append(np.full(len(x.test.strain), np.nan))
            else:
                rows.append(np.interp(x.test.strain, r[0], r[1], right=np.nan))
        out.append(np.array(rows))
        k += n_seeds
    return out, k


def _mean_curves(pp: list[np.ndarray]) -> list[np.ndarray | None]:
    """Mean over packings per test (nan where a packing failed: relative_error then charges FAILED_ERROR)."""
    return [np.mean(a, axis=0) if len(a) else None for a in pp]


def _spread(pp: list[np.ndarray], tests) -> float:
    """RMS deviation of one packing's curve from the mean over packings, relative to the RMS measured stress [-]."""
    vals = []
    for a, x in zip(pp, tests):
        ok = np.all(np.isfinite(a), axis=0)
        if a.shape[0] < 2 or not ok.any():
            continue
        dev = a[:, ok] - a[:, ok].mean(axis=0)
        scale = math.sqrt(float(np.mean(x.test.stress[ok] ** 2))) or 1.0
        vals.append(math.sqrt(float(np.mean(dev**2)) * a.shape[0] / (a.shape[0] - 1)) / scale)
    return _combine(vals) if vals else float("nan")


class _Emulator:
    """Per-packing curves of one candidate at a few unit coordinates of its added parameter; interpolated."""

    def __init__(self, dim: Dimension):
        self.dim = dim
        self.u: list[float] = []
        self.pp: list[list[np.ndarray]] = []
        self.anchor: tuple[float, float, list[np.ndarray]] | None = None
        """(u, c, curves): a refinement run at the fitted modulus c·E₁ (its curves divided by c)."""
        self.refined: list[tuple[float, float]] = []
        """(u, c) of every refinement run."""
        self.check = float("nan")
        """Relative RMS error of the emulator's prediction at the last refinement against its run [-]."""

    def add(self, u: float, pp: list[np.ndarray]) -> None:
        self.u.append(float(u))
        self.pp.append(pp)

    def usable(self) -> tuple[np.ndarray, list[list[np.ndarray]]]:
        """Points whose every packing ran through every test (sorted, duplicates merged)."""
        keep = {}
        for u, pp in zip(self.u, self.pp):
            if all(np.all(np.isfinite(a)) for a in pp):
                keep[round(u, 9)] = pp
        us = np.array(sorted(keep))
        return us, [keep[u] for u in sorted(keep)]

    def evaluate(self, grid: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]] | None:
        """(grid within the usable range, per test an array (len(grid), n_seeds, n_points))."""
        us, pps = self.usable()
        if len(us) == 0:
            return None
        if len(us) == 1:
            g = us.copy()
            return g, [pps[0][t][None] for t in range(len(pps[0]))]
        from scipy.interpolate import PchipInterpolator

        g = grid[(grid >= us[0]) & (grid <= us[-1])]
        g = np.unique(np.concatenate([g, us]))
        out = []
        for t in range(len(pps[0])):
            y = np.stack([pp[t] for pp in pps])  # (K, n_seeds, n_points)
            at = np.concatenate([g, [self.anchor[0]]]) if self.anchor else g
            if np.all(y > 0):
                # in log stress: a parameter that moves the curve's level by a factor per unit
                # (the power law's (δ/δ_ref)^(m-1), an adhesion against the confinement) is
                # then near linear, and the interpolant stays positive
                out.append(np.exp(PchipInterpolator(us, np.log(y), axis=0)(at)))
            else:
                out.append(PchipInterpolator(us, y, axis=0)(at))
        if self.anchor is not None and us[0] <= self.anchor[0] <= us[-1]:
            # re-anchored at the fitted modulus: the curves at E₁ shifted by what the run at
            # c·E₁ (scaled back by c) differs from them at the anchor. Scaling a curve by c is
            # exact only for a law homogeneous in E_c with nothing else in Pa; the confining
            # or seating stress is not, so far from E₁ the shift removes the scaling's error
            # to first order in the parameter's distance from the anchor
            shift = [a - o[-1] for a, o in zip(self.anchor[2], out)]
            out = [o[:-1] + d[None] for o, d in zip(out, shift)]
        elif self.anchor is not None:
            out = [o[:-1] for o in out]
        return g, out


def _profile(g, curves_g, tests, seed_index: int | None = None, bounds=(0.0, math.inf)):
    """Per grid value: the best scale c (within ``bounds``) and the training error e of the scaled (mean, or one packing's) curve."""
    cs, es = np.empty(len(g)), np.empty(len(g))
    for i in range(len(g)):
        if seed_index is None:
            cv = [a[i].mean(axis=0) for a in curves_g]
        else:
            cv = [a[i, seed_index] for a in curves_g]
        cs[i], es[i] = best_scale(cv, tests, *bounds)
    return cs, es


def run_staged(
    measured: MeasuredSet,
    options: DiagnosisOptions,
    sim,
    progress=None,
    partial: Callable[[dict], None] | None = None,
) -> dict:
    """The staged analysis (module docstring); returns diagnosis.json's content."""
    t_start = time.perf_counter()
    tests = _split(measured, options)
    from .. import scenarios

    sc = scenarios.get(options.scenario)
    lo_E, hi_E = (float(v) for v in options.calibrate["modulus"])
    mod_dim = Dimension("modulus", lo_E, hi_E, log=True)
    durations = [float(x.test.max_strain / x.rate) for x in tests if np.isfinite(x.rate) and x.rate > 0] or [1.0]
    scale = {
        "durations_s": durations,
        "stress_Pa": max(float(x.test.stress.max()) for x in tests),
        "radius_m": float(np.mean([x.params.get("radius", 0.2e-3) for x in tests])),
    }
    names = options.candidate_names()
    base_params = sc.validate(dict(options.fixed))
    models: dict[str, Model] = {n: candidate_space(n, [mod_dim], base_params, scale) for n in names}
    # what each model can follow (limits.simulated_to: past it every specimen of its contact law
    # measured had failed). A candidate that cannot follow the measured range would fail there
    # whatever its parameter: it is charged as failed without being simulated. The baseline, the
    # reference of every gain, is simulated and fitted over its law's range (limits.strain_reach).
    data_max = max(float(x.test.max_strain) for x in tests)

    def reach_of(params: dict) -> tuple[float, str]:
        """(strain past which the model is not simulated, why): limits.simulated_to."""
        if options.scenario != "compression":
            return math.inf, ""
        return simulated_to({**options.fixed, **params})

    base_reach, base_why = reach_of({})
    beyond = base_reach < data_max
    fit_reach = strain_reach(options.fixed)[0]  # where the baseline's curve is worth fitting
    unfollowed = {n: r for n in names if (r := reach_of(models[n].fixed))[0] < data_max}
    skipped = list(unfollowed)
    names = [n for n in names if n not in unfollowed]
    seeds = [options.seed_offset + q for q in range(options.seeds)]
    vseeds = [options.seed_offset + options.seeds + q for q in range(options.verify_seeds)]
    ns, nt = len(seeds), len(tests)
    per_point = ns * nt
    n_steer_extra = 2
    planned = (
        2 * per_point
        + sum(
            (options.points + n_steer_extra) if n in STEERS else (1 if _is_switch(n) else options.points) for n in names
        )
        * per_point
        + options.refine * len(names) * per_point
        + (1 + len(names)) * nt * len(vseeds)
    )
    run = _Runner(sim, planned, progress)
    E_ref = mod_dim.from_unit(0.5)

    # common packings, calibration's and verification's in one genesis batch
    tmp = tempfile.TemporaryDirectory(prefix="gelsweep-packings-")
    packings = vpack = None
    if hasattr(sim, "make_packings") and getattr(sim, "has_packings", True):
        if progress:
            progress(0.0, f"genesis of {nt * (ns + len(vseeds))} common packings")
        try:
            allp = sim.make_packings([dict(x.params, modulus=E_ref) for x in tests], seeds + vseeds, tmp.name)
        except RuntimeError as e:
            raise RuntimeError(
                f"{e}; the common packings are made at the middle of the calibration box (modulus = {E_ref:.4g}): "
                "narrow the box to values that can carry the specimen's weight"
            ) from e
        packings = [p[:ns] for p in allp]
        vpack = [p[ns:] for p in allp]

    def jobs_for(params: dict, which=None, sds=None) -> list:
        which = packings if which is None else which
        sds = seeds if sds is None else sds
        out = []
        params = tie(params)
        for ti, x in enumerate(tests):
            p = dict(x.params)
            p.update(params)
            r = reach_of(params)[0]
            if r < data_max:  # it cannot follow the measured range: simulated where it is fitted
                r = strain_reach({**options.fixed, **params})[0]
            if p["max_strain"] > 1.02 * r:  # past its reach it would only fail: stop there
                p["max_strain"] = 1.02 * r
                p["strain_increment"] = min(float(p["strain_increment"]), p["max_strain"] / 40.0)
            for si, s in enumerate(sds):
                out.append((dict(p, packing=which[ti][si]) if which else p, s))
        return out

    state: dict = {"stage": "baseline", "complete": False}

    def emit():
        if partial:
            partial(
                dict(
                    state,
                    simulations=run.done,
                    planned_simulations=run.planned,
                    wall_time_s=time.perf_counter() - t_start,
                    batches=run.batches,
                )
            )

    # 1. baseline: E_ref, then the anchor E₁
    runs = run(jobs_for({"modulus": E_ref}), "baseline at the box's middle modulus")
    pp_ref, _ = _per_packing(runs, 0, tests, ns)
    for ti, x in enumerate(tests):  # the stress each test's curve starts at (modulus-free)
        first = [r[1][0] for r in runs[ti * ns : (ti + 1) * ns] if r is not None and len(r[1]) and r[0][0] == 0.0]
        x.offset = float(np.mean(first)) if first else 0.0
    # the baseline's modulus is fitted on the strains it can follow
    btests = _within(tests, fit_reach) if beyond else tests
    c1, _ = best_scale(_mean_curves(pp_ref), btests, lo_E / E_ref, hi_E / E_ref)
    E1 = c1 * E_ref
    runs = run(jobs_for({"modulus": E1}), "baseline at the scaled modulus")
    pp_1, _ = _per_packing(runs, 0, tests, ns)
    # how each test's curve follows the modulus, from two moduli at least BETA_STEP apart in log
    if abs(math.log(c1)) >= BETA_STEP:
        pp_lo, pp_hi, k = pp_ref, pp_1, c1
    else:
        k = math.exp(BETA_STEP)
        run.planned += per_point
        runs = run(jobs_for({"modulus": E1 * k}), "baseline at a second modulus: how the curves follow it")
        pp_lo, pp_hi = pp_1, _per_packing(runs, 0, tests, ns)[0]
    exponents = modulus_exponents(pp_lo, pp_hi, k, btests)
    for e, x, bx in zip(exponents, tests, btests):
        x.beta = bx.beta = e["beta"]
        e["beta"] = np.asarray(e["beta"]).tolist()
    # the scaling check: the curve predicted for E₁ by scaling the E_ref one against the one run there
    pred = [scaled(a, c1, x) for a, x in zip(_mean_curves(pp_ref), tests)]
    mean_1 = _mean_curves(pp_1)
    scaling_error = _combine([_scaling_dev(p_, b, x.train) for p_, b, x in zip(pred, mean_1, btests)])
    # a stress parameter (adhesion, a bond strength) follows a scale c of the curves as c^B: at
    # β = 1 a curve scaled by c is the model at c·E_c with every stress times c (σ_a/E_c fixed);
    # where strength sets the curve (β → 0) the scale moves neither
    B = mean_exponent(tests)
    c2, _ = best_scale(mean_1, btests, lo_E / E1, hi_E / E1)
    if B < 1.0 and abs(math.log(c2)) > RECENTER:
        # E₁ came from scaling the first batch by c as if β were 1: the baseline once more at
        # the modulus the measured exponents fit, its anchor from here on
        E1 *= c2
        run.planned += per_point
        runs = run(jobs_for({"modulus": E1}), "baseline at the modulus the measured exponents fit")
        pp_1, _ = _per_packing(runs, 0, tests, ns)
        mean_1 = _mean_curves(pp_1)
        c2, _ = best_scale(mean_1, btests, lo_E / E1, hi_E / E1)
    base_fit = [scaled(a, c2, x) for a, x in zip(mean_1, tests)]
    patterns = _patterns(*(_cut(tests, base_fit, fit_reach) if beyond else (tests, base_fit)))
    if beyond:
        patterns.append(
            {
                "name": "beyond_the_baseline_range",
                "detected": True,
                "evidence": f"the measured curves run to strain {data_max:.3g}; no model of the baseline's "
                f"contact law follows past {base_reach:g} ({base_why}), so the baseline is simulated and its "
                f"modulus fitted to {fit_reach:g}, and every model of its law is charged as failed beyond "
                f"({FAILED_ERROR:g} relative error per test)"
                + (f": {', '.join(skipped)} not simulated" if skipped else ""),
            }
        )
    patterns += _unloading_patterns(measured)
    detected = {p["name"] for p in patterns if p.get("detected")}
    state.update(
        stage="candidates",
        baseline={
            "modulus": c2 * E1,
            "anchor_modulus": E1,
            "modulus_scaling_error": scaling_error,
            "modulus_exponents": exponents,
        },
        patterns=patterns,
    )
    emit()

    grid = np.linspace(0.0, 1.0, GRID)

    def scale_bounds(n: str) -> tuple[float, float]:
        """The scales that keep the candidate's modulus in its box (the prior's support: the
        calibration box, times the law factor of a stiffness-law switch)."""
        box = models[n].dims[0]
        at = E_of[n] * (emus[n].dim.low if _is_switch(n) else 1.0)
        return box.low / at, box.high / at

    def fit(n: str) -> dict:
        """The candidate's emulated best (u, c) and its training error; None if nothing usable."""
        m, emu = models[n], emus[n]
        ev = emu.evaluate(grid)
        if ev is None:
            return {"u": None}
        g, cg = ev
        cs, es = _profile(g, cg, tests, None, scale_bounds(n))
        sel = np.ones(len(g), bool)
        if n in steered:
            side = STEERS[n][1]
            sel = g >= m.null_unit + NULL_MARGIN if side == "above" else g <= m.null_unit - NULL_MARGIN
            if not sel.any():
                sel = np.ones(len(g), bool)
        cand = np.where(sel, es, np.inf)
        i = int(np.argmin(cand))
        return {
            "u": float(g[i]),
            "c": float(cs[i]),
            "train": float(es[i]),
            "g": g,
            "cg": cg,
            "cs": cs,
            "es": es,
            "sel": sel,
        }

    # 2. candidates on a few values each, at E₁: one batch per candidate, so that what is
    # known is written out (partial) after each
    emus: dict[str, _Emulator] = {}
    E_of = dict.fromkeys(names, E1)  # each candidate's anchor modulus: its curves are simulated there
    steered: dict[str, str] = {}
    fits: dict[str, dict] = {}
    state["candidates"] = {}
    for n in names:
        m = models[n]
        if _is_switch(n):
            f = m.dims[0].low / mod_dim.low  # the law factor: same k_n for equal radii
            emus[n] = _Emulator(Dimension("modulus_factor", f, f))
            values = [(0.0, dict(m.fixed, modulus=E1 * f))]
        else:
            dim = m.dims[-1]
            emus[n] = _Emulator(dim)
            if m.null_unit is not None:  # nested: the baseline's curves are this model's at its null
                emus[n].add(m.null_unit, pp_1)
            steer = STEERS.get(n)
            if steer and steer[0] in detected:
                # steered: two more values, all on the side the pattern points to
                steered[n] = steer[0]
                if steer[1] == "above":
                    us = np.linspace(min(m.null_unit + NULL_MARGIN, 1.0), 1.0, options.points + n_steer_extra)
                else:
                    us = np.linspace(0.0, max(m.null_unit - NULL_MARGIN, 0.0), options.points + n_steer_extra)
            else:
                # spread over the box up to its top, the null (simulated already) excluded;
                # a model without a null (bonds: no strength is "off") spans the whole box
                us = (
                    np.linspace(0.0, 1.0, options.points + 1)[1:]
                    if m.null_unit is not None
                    else np.linspace(0.0, 1.0, options.points)
                )
            values = [(float(u), dict(m.fixed, modulus=E1, **{dim.name: dim.from_unit(float(u))})) for u in us]
        jobs: list = []
        for _, params in values:
            jobs += jobs_for(params)
        runs = run(jobs, f"candidate {n}, {len(values)} value(s)")
        k = 0
        for u, _ in values:
            pp, k = _per_packing(runs, k, tests, ns)
            emus[n].add(u, pp)
        fits[n] = fit(n)
        if not _is_switch(n) and fits[n]["u"] is not None and abs(math.log(fits[n]["c"])) > RECENTER:
            # the fit wants a modulus far from E₁, where scaling E₁'s curves is not exact (a
            # stress in Pa, the confining or seating stress, does not scale; with a power law
            # the curve's shape then depends on p/E_c): the same values once more at c·E₁,
            # the candidate's own anchor modulus from here on
            E_of[n] = E1 * fits[n]["c"]
            dim = m.dims[-1]
            emus[n] = _Emulator(dim)
            again = sorted({float(u) for u, _ in values} | ({m.null_unit} if m.null_unit is not None else set()))
            jobs = []
            for u in again:
                jobs += jobs_for(dict(m.fixed, modulus=E_of[n], **{dim.name: dim.from_unit(u)}))
            run.planned += len(jobs)  # not planned: the progress bar's total grows by it
            runs = run(jobs, f"candidate {n} again at its fitted modulus, {len(again)} value(s)")
            k = 0
            for u in again:
                pp, k = _per_packing(runs, k, tests, ns)
                emus[n].add(u, pp)
            fits[n] = fit(n)
        state["candidates"][n] = _fit_summary(m, emus[n], fits[n], E_of[n], B)
        emit()
    state["stage"] = "refinement"

    # 3. refinement: each candidate at its emulated best
    settled: set[str] = set()  # switches whose refit moved the modulus by less than SETTLED: run once more for nothing
    for _ in range(options.refine):
        ref_jobs, owners = [], []
        for n in names:
            f, m = fits[n], models[n]
            if f["u"] is None or n in settled:
                continue
            if _is_switch(n):
                ref_jobs += jobs_for(dict(m.fixed, modulus=E_of[n] * emus[n].dim.low * f["c"]))
                owners.append((n, f["c"]))
                continue
            # at its fitted modulus c·E₁ (a stress parameter scaled with it): the emulator is
            # then re-anchored there (_Emulator.evaluate)
            dim = m.dims[-1]
            v = dim.from_unit(f["u"]) * (f["c"] ** B if dim.name in STRESS_PARAMETERS else 1.0)
            ref_jobs += jobs_for(dict(m.fixed, modulus=E_of[n] * f["c"], **{dim.name: v}))
            owners.append((n, (f["u"], f["c"])))
        runs = run(ref_jobs, "refinement at each candidate's emulated best and fitted modulus")
        k = 0
        for n, uc in owners:
            pp, k = _per_packing(runs, k, tests, ns)
            f = fits[n]
            if not _is_switch(n) and f["u"] is not None:
                # the emulator checked by a simulation: its prediction there against the run
                i = int(np.argmin(np.abs(f["g"] - f["u"])))
                pred = [scaled(a[i].mean(axis=0), f["c"], x) for a, x in zip(f["cg"], tests)]
                emus[n].check = _combine(
                    [
                        _scaling_dev(p_, a.mean(axis=0), np.ones(len(x.test.strain), bool))
                        for p_, a, x in zip(pred, pp, tests)
                    ]
                )
            if _is_switch(n):
                emus[n].pp[0] = [unscaled(a, uc, x) for a, x in zip(pp, tests)]  # at c·E₁f: back to E₁f
                # the law's curve re-run at its fitted modulus, divided by the scale: the
                # scaling error of the switch is then in the emulator, not only in the check
            elif all(np.all(np.isfinite(a)) for a in pp):
                emus[n].refined.append(uc)
                if abs(math.log(uc[1])) <= RECENTER:
                    # near the anchor modulus, where scaling holds: one more value of the
                    # emulator, at its best (each refinement resolves the minimum further)
                    emus[n].add(uc[0], [unscaled(a, uc[1], x) for a, x in zip(pp, tests)])
                else:
                    emus[n].anchor = (uc[0], uc[1], [unscaled(a, uc[1], x) for a, x in zip(pp, tests)])
        fits = {n: fit(n) for n in names}
        for n, uc in owners:
            if _is_switch(n) and fits[n]["u"] is not None and abs(math.log(fits[n]["c"] / uc)) < SETTLED:
                settled.add(n)
        state.update(candidates={n: _fit_summary(models[n], emus[n], fits[n], E_of[n], B) for n in names})
        emit()

    # 4. verification on fresh packings
    state["stage"] = "verification"
    emit()

    def model_params(n: str | None) -> dict:
        if n is None:
            return {"modulus": c2 * E1}
        f, m = fits[n], models[n]
        if _is_switch(n):
            return dict(m.fixed, modulus=E_of[n] * emus[n].dim.low * f["c"])
        dim = m.dims[-1]
        v = dim.from_unit(f["u"])
        if dim.name in STRESS_PARAMETERS:
            v *= f["c"] ** B
        return dict(m.fixed, modulus=E_of[n] * f["c"], **{dim.name: v})

    def is_null(n: str) -> bool:
        f, m = fits[n], models[n]
        return m.null_unit is not None and f["u"] is not None and abs(f["u"] - m.null_unit) < 1e-9

    vnames = [None] + [n for n in names if fits[n]["u"] is not None and not is_null(n)]
    vjobs = []
    for n in vnames:
        vjobs += jobs_for(model_params(n), vpack, vseeds)
    runs = run(vjobs, "verification of every model's best on fresh packings")
    tmp.cleanup()
    nv = len(vseeds)
    verified = {}
    k = 0
    for n in vnames:
        pp, k = _per_packing(runs, k, tests, nv)
        curves = _mean_curves(pp)
        verified[n] = {
            "curves": curves,
            "train_error": _error_at(curves, tests, 1.0, "train"),
            "heldout_error": _error_at(curves, tests, 1.0, "held"),
            "heldout_error_per_packing": [_error_at([a[si] for a in pp], tests, 1.0, "held") for si in range(nv)],
            "packing_spread": _spread(pp, tests),
        }
    for n in names:
        if n not in verified:
            verified[n] = verified[None]
    vb = verified[None]
    best_v = min(verified.values(), key=lambda v: v["train_error"])
    residuals = [
        (x.test.stress - cv)[x.train] / (math.sqrt(float(np.mean(x.test.stress[x.train] ** 2))) or 1.0)
        for cv, x in zip(best_v["curves"], tests)
        if cv is not None and x.train.any()
    ]
    n_eff = _effective_points(residuals)

    # intervals
    m_pack = float(options.measured_packings)

    def n_eff_of(curves, tests=tests) -> float:
        res = [
            (x.test.stress - cv)[x.train] / (math.sqrt(float(np.mean(x.test.stress[x.train] ** 2))) or 1.0)
            for cv, x in zip(curves, tests)
            if cv is not None and x.train.any()
        ]
        return _effective_points(res)

    def modulus_interval(
        anchor: float, cg_best: list[np.ndarray], c_best: float, model_error: float, tests=tests
    ) -> list[float]:
        """The modulus's profile (e² over the scale) and its per-packing scatter."""
        mean = [a.mean(axis=0) for a in cg_best]
        ne = n_eff_of([scaled(v, c_best, x) for v, x in zip(mean, tests)], tests)
        items, failed, nn = _scale_data(mean, tests)
        cgrid = c_best * np.exp(np.linspace(-1.5, 1.5, 3001))
        e2 = _sum_e2(items, failed, cgrid) / max(nn, 1)
        prof = profile_interval(anchor * cgrid, e2, ne, model_error)
        per = [best_scale([a_[si] for a_ in cg_best], tests)[0] for si in range(ns)]
        sp = float(np.std(np.log(per), ddof=1)) if ns > 1 else float("nan")
        return combine_interval(anchor * c_best, prof, sp, ns, m_pack, True)

    base_iv = {"modulus": modulus_interval(E1, pp_1, c2, scaling_error, btests)}
    cand_out = []
    for n in names:
        f, m, emu = fits[n], models[n], emus[n]
        s = _fit_summary(m, emu, f, E_of[n], B)
        s["name"], s["mechanism"], s["added"] = n, m.mechanism, list(m.added)
        s["steered_by"] = steered.get(n)
        s["anchor_modulus"] = E_of[n]
        s["emulator_error"] = emu.check
        iv: dict = {}
        if f["u"] is not None:
            i = int(np.argmin(np.abs(f["g"] - f["u"])))
            cg_best = [a[i] for a in f["cg"]]
            anchor = E_of[n] * (emu.dim.low if _is_switch(n) else 1.0)
            iv["modulus"] = modulus_interval(anchor, cg_best, f["c"], emu.check)
            if not _is_switch(n):
                dim = m.dims[-1]
                g, cs, es = f["g"], f["cs"], f["es"]
                vals = np.array([dim.from_unit(float(u)) for u in g])
                if dim.name in STRESS_PARAMETERS:
                    vals = vals * cs**B
                ne = n_eff_of([scaled(a.mean(axis=0), f["c"], x) for a, x in zip(cg_best, tests)])
                prof = profile_interval(vals, es**2, ne, emu.check)
                per = []
                for si in range(ns):
                    csi, esi = _profile(g, f["cg"], tests, si, scale_bounds(n))
                    j = int(np.argmin(np.where(f["sel"], esi, np.inf)))
                    per.append(vals[j] * (csi[j] / cs[j]) ** B if dim.name in STRESS_PARAMETERS else vals[j])
                per = np.array(per)
                sp = float("nan")
                if ns > 1 and not dim.log:
                    sp = float(np.std(per, ddof=1))
                elif ns > 1 and np.all(per > 0):
                    sp = float(np.std(np.log(per), ddof=1))
                lo_v, hi_v = combine_interval(float(vals[i]), prof, sp, ns, m_pack, dim.log)
                if dim.name not in STRESS_PARAMETERS:  # the box is the prior's support
                    lo_v, hi_v = max(lo_v, dim.low), min(hi_v, dim.high)
                iv[dim.name] = [lo_v, hi_v]
                s["per_packing"] = {dim.name: per.tolist()}
                # the modulus profiled over the parameter too: along the valley of the error
                # (a power law's exponent against the modulus) every value inside the
                # parameter's interval brings its own best modulus
                inside = (vals >= lo_v) & (vals <= hi_v) & np.isfinite(cs)
                if inside.any():
                    along = anchor * cs[inside]
                    iv["modulus"] = [
                        min(iv["modulus"][0], float(along.min())),
                        max(iv["modulus"][1], float(along.max())),
                    ]
        s["intervals"] = iv
        v = verified[n]
        s["calibration_train_error"] = s.pop("train_error_emulated", float("nan"))
        s["train_error"], s["heldout_error"] = v["train_error"], v["heldout_error"]
        s["heldout_error_per_packing"] = v["heldout_error_per_packing"]
        s["best_is_baseline"] = is_null(n)
        if s["best_is_baseline"]:
            s["parameters"].update(m.null)
        s["bic"] = _bic(s["train_error"], n_eff, len(m.dims))
        s["simulated_to_strain"] = reach_of(m.fixed)[0]
        cand_out.append(s)
    for n in skipped:
        m = models[n]
        r, why = unfollowed[n]
        cand_out.append(
            {
                "name": n,
                "mechanism": m.mechanism,
                "added": list(m.added),
                "parameters": dict(m.fixed),
                "intervals": {},
                "samples": 0,
                "simulated": False,
                "simulated_to_strain": r,
                "note": f"not simulated: it follows strain to {r:g} only ({why}), the measured curves run to "
                f"{data_max:.3g}; charged as failed ({FAILED_ERROR:g} per test)",
                "train_error": FAILED_ERROR,
                "heldout_error": FAILED_ERROR,
                "heldout_error_per_packing": [],
                "best_is_baseline": False,
                "bic": _bic(FAILED_ERROR, n_eff, len(m.dims)),
            }
        )
    bsum = {
        "parameters": {"modulus": c2 * E1},
        "intervals": base_iv,
        "uncertainty": {"modulus": {"low": base_iv["modulus"][0], "high": base_iv["modulus"][1], "mean": c2 * E1}},
        "train_error": vb["train_error"],
        "heldout_error": vb["heldout_error"],
        "heldout_error_per_packing": vb["heldout_error_per_packing"],
        "calibration_train_error": best_scale(mean_1, tests)[1],
        "packing_spread": vb["packing_spread"],
        "calibration_packing_spread": _spread(pp_1, tests),
        "samples": 2,
        "anchor_modulus": E1,
        "modulus_scaling_error": scaling_error,
        "modulus_exponents": exponents,
        "simulated_to_strain": fit_reach if beyond else base_reach,
        "fitted_to_strain": fit_reach if beyond else data_max,
    }
    if beyond:  # its fit where it can follow, beside the errors charged over the whole range
        bsum["train_error_within_fit"] = _error_at(vb["curves"], btests, 1.0, "train")
        bsum["heldout_error_within_fit"] = _error_at(vb["curves"], btests, 1.0, "held")
    bsum["bic"] = _bic(bsum["train_error"], n_eff, 1)
    for s in cand_out:
        s["delta_bic"] = bsum["bic"] - s["bic"]
        verdict = justification(bsum["heldout_error"], s["heldout_error"], s["delta_bic"], bsum["packing_spread"], nv)
        s["heldout_gain"], s["beats_packing_noise"], s["justified"] = (
            verdict["heldout_gain"],
            verdict["beats_packing_noise"],
            verdict["justified"],
        )
        if s["best_is_baseline"]:
            s["justified"] = False
    justified = [c for c in cand_out if c["justified"]]
    cause = pick_cause(justified, packing_noise(bsum["packing_spread"], nv))
    ext_curves = verified[cause["name"]]["curves"] if cause else vb["curves"]
    curves = curves_summary(tests, vb["curves"], ext_curves)
    return {
        "cause": cause["name"] if cause else None,
        "mechanism": cause["mechanism"] if cause else None,
        "parameters": cause["parameters"] if cause else {},
        "intervals": cause["intervals"] if cause else base_iv,
        "baseline_error": bsum["heldout_error"],
        "extended_error": cause["heldout_error"] if cause else bsum["heldout_error"],
        "heldout_gain": cause["heldout_gain"] if cause else 0.0,
        "candidates": cand_out,
        "baseline": bsum,
        "patterns": patterns,
        "curves": curves,
        "tests": tests_summary(tests),
        "packing_spread": bsum["packing_spread"],
        "packing_noise": packing_noise(bsum["packing_spread"], nv),
        "verification_seeds": vseeds,
        "criteria": {
            "min_delta_bic": MIN_DELTA_BIC,
            "min_heldout_gain": MIN_HELDOUT_GAIN,
            "effective_points": n_eff,
            "train_strain_fraction": TRAIN_STRAIN_FRACTION,
            "error": "RMS(simulated - measured)/RMS(measured), per test, RMS over tests",
            "interval": "90 %: profile likelihood over the emulator (modulus refitted), Δχ² = n_eff (e² − e²_min)/e²_min ≤ 2.71, "
            "in quadrature with Student's t (packings − 1 degrees of freedom) × the per-packing fits' spread "
            "× √(1/packings + 1/measured_packings)",
        },
        "options": options.to_json(),
        "simulations": run.done,
        "simulations_run": sum(b["simulations_run"] for b in run.batches),
        "particle_steps": sum(b["particle_steps"] for b in run.batches),
        "batches": run.batches,
        "wall_time_s": time.perf_counter() - t_start,
    }


def pick_cause(justified: list[dict], noise: float) -> dict | None:
    """The justified candidate with the lowest held-out error, or, among those within the packing
    noise of it (which held-out data cannot tell apart), the one with the largest ΔBIC.

    Measured: rolling resistance and adhesion both justified on adhesion data, held-out gains
    0.598 and 0.594 (0.3 % of the error apart, the packing noise ~5 %), ΔBIC 21.0 and 28.6.
    """
    if not justified:
        return None
    best = min(c["heldout_error"] for c in justified)
    tied = [c for c in justified if c["heldout_error"] - best <= (noise if math.isfinite(noise) else 0.0)]
    return max(tied, key=lambda c: c["delta_bic"])


def _scaling_dev(pred, ran, mask) -> float:
    """RMS of (scaled prediction − the run at that modulus) over ``mask``, relative to the run's RMS [-]."""
    if pred is None or ran is None or not mask.any():
        return float("nan")
    ok = mask & np.isfinite(pred) & np.isfinite(ran)
    if not ok.any():
        return float("nan")
    return math.sqrt(float(np.mean((pred[ok] - ran[ok]) ** 2))) / (math.sqrt(float(np.mean(ran[ok] ** 2))) or 1.0)


def _fit_summary(m: Model, emu: _Emulator, f: dict, E1: float, beta: float = 1.0) -> dict:
    """A candidate's calibrated parameters (from its emulator) and the values it simulated.

    ``beta``: the tests' mean modulus exponent (a stress parameter follows the scale as c^β)."""
    if f["u"] is None:
        return {
            "parameters": dict(m.fixed),
            "samples": 0,
            "train_error_emulated": float("nan"),
            "baseline_samples_reused": 0,
        }
    if _is_switch(m.name):
        params = dict(m.fixed, modulus=E1 * emu.dim.low * f["c"])
    else:
        dim = m.dims[-1]
        v = dim.from_unit(f["u"])
        if dim.name in STRESS_PARAMETERS:
            v *= f["c"] ** beta
        params = tie({"modulus": E1 * f["c"], dim.name: v} | dict(m.fixed))
    nested = m.null_unit is not None
    return {
        "parameters": params,
        "samples": len(emu.u) - (1 if nested else 0),
        "baseline_samples_reused": 1 if nested else 0,
        "train_error_emulated": f["train"],
        "simulated_values": sorted(m.dims[-1].from_unit(u) for u in emu.u) if not _is_switch(m.name) else [],
        "refined_at": [
            {m.dims[-1].name: m.dims[-1].from_unit(u), "modulus": E1 * c}
            for u, c in emu.refined
            if not _is_switch(m.name)
        ],
    }
