"""Calibrate the baseline, name where it misses, try the candidate causes, pick the one that earns its place.

Every calibration iteration of every model (baseline and candidates) is ONE engine batch:
``samples × tests × seeds`` worlds per model. The parameter search is an iterative Bayesian
filter (as GrainLearning's): samples carry likelihood weights exp(-(e² - e_min²)/(2h²)),
with h set so that a quarter of them count (effective sample size), and the next samples
are drawn around resampled ones with the weighted covariance. Every model's simulations use
the same packing seeds (common random numbers), so packing noise does not pass for a
parameter effect between samples.

Data split: a model is fitted to the *training* points and judged on *held-out* points it
never saw: whole tests (by default the middle-rate test when there are three or more) and
the top quarter of every training test's strain range (extrapolation). A candidate is
justified when it improves the information criterion (BIC with the effective number of
independent points, since neighbouring residuals of a curve are correlated) by at least
:data:`MIN_DELTA_BIC`, lowers the held-out error by at least :data:`MIN_HELDOUT_GAIN`, and
lowers it by more than the packing noise of the verified errors (how far one packing's curve
strays from the mean of the packings, over the square root of the number of verification
packings, since each verified error is that of the mean curve over them).
The cause named is the justified candidate with the largest held-out gain.

A candidate whose added parameter has an "off" value (exponent 1, no arm, no rolling
resistance, no adhesion, platens as the walls) contains the baseline: the baseline's
simulations count as its samples too. All errors and the packing noise that the selection
uses come from a last verification batch: every model's best parameters re-run on fresh
packings (at least two) that no calibration saw, so that the best of many noisy samples
does not pass for a better model.
"""

from __future__ import annotations

import math
import tempfile
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..params import ParamError
from .candidates import Dimension, Model, candidate_space, tie
from .measured import MeasuredSet, MeasuredTest
from .options import DiagnosisOptions

__all__ = ["run_diagnosis", "EngineSimulator", "MIN_DELTA_BIC", "MIN_HELDOUT_GAIN", "relative_error"]

MIN_DELTA_BIC = 6.0  # "strong" evidence on Kass & Raftery's scale
MIN_HELDOUT_GAIN = 0.10  # at least 10 % lower error on data the fit never saw
TRAIN_STRAIN_FRACTION = 0.75  # points above this fraction of a test's largest strain are held out
FAILED_ERROR = 10.0  # relative error charged to a sample whose simulation failed

Job = tuple[dict, int]  # (scenario parameters, packing seed)
Simulate = Callable[[list[Job], Callable[[float, str], None] | None], list[tuple[np.ndarray, np.ndarray] | None]]


RATE_PARAMETERS = {
    "compression": ("platen_speed", "platen_speed_used_m_per_s"),
    "periodic": ("strain_rate", "strain_rate_per_s"),
}
"""Scenario → (its nominal loading rate's parameter, the metric of the rate it ran at)."""
LOADING_ONLY = ("platen_speed", "strain_rate", "max_strain", "strain_increment")
"""Parameters that genesis (a common packing) does not read: packings that differ only in them are one."""


def _key(params: dict, drop: tuple[str, ...]) -> str:
    return repr(sorted((k, repr(v)) for k, v in params.items() if k not in drop))


class EngineSimulator:
    """Runs a list of jobs as one batch of the scenario; returns (strain, stress [Pa]) or None per job.

    On CPU, ``processes`` > 1 splits each batch (not the common packings' genesis) into that
    many sub-batches run side by side (same results bit for bit, see ``gelsweep.engine.scenarios.parallel``).

    Tests that differ only in their nominal rate are one simulation under the quasi-static
    speed-up: every one of them runs at the rate whose inertial number is the target (the
    nominal rate only where it is faster), and with no relaxation time (the only parameter in
    seconds) nothing else reads the rate. Such jobs run once, at the slowest nominal rate;
    the rate it ran at (a metric) proves the others equal, bit for bit, or they run after.
    """

    def __init__(self, scenario: str = "compression", device: str = "cpu", processes: int = 1):
        self.scenario = scenario
        self.device = device
        self.processes = processes
        self.particle_steps = 0  # of every simulation run so far (the common packings' genesis not counted)
        self.simulations = 0  # run so far: jobs that shared one simulation count once

    @property
    def has_packings(self) -> bool:
        """Whether the scenario can start from common packings (compression's specimens, periodic cells)."""
        return self.scenario in ("compression", "periodic")

    def make_packings(self, params: list[dict], seeds: list[int], folder) -> list[list[str]]:
        """One packing per (test parameters, seed), made once: every sample then starts from it.

        Tests whose parameters differ only in :data:`LOADING_ONLY` share their packings
        (genesis does not read them: tests/engine/diagnosis/test_shared_runs.py).
        """
        from .. import scenarios
        from ..scenarios import Case
        from ..scenarios.compression import make_packings
        from ..scenarios.periodic import make_cell_packings

        make = make_cell_packings if self.scenario == "periodic" else make_packings
        sc = scenarios.get(self.scenario)
        distinct: dict[str, int] = {}
        owner = [distinct.setdefault(_key(p, LOADING_ONLY), len(distinct)) for p in params]
        firsts = [params[owner.index(k)] for k in range(len(distinct))]
        cases = [Case(f"p{k}_{s}", sc.validate(p), s) for k, p in enumerate(firsts) for s in seeds]
        # a folder of its own per call: the files are named by their index in the call, and a
        # second call into the same folder (the filter's verification packings) would overwrite the first's
        paths = make(cases, self.device, tempfile.mkdtemp(prefix="call-", dir=folder))
        per = [paths[k * len(seeds) : (k + 1) * len(seeds)] for k in range(len(firsts))]
        return [list(per[owner[k]]) for k in range(len(params))]

    def _rate_free(self, params: dict) -> bool:
        return (
            self.scenario in RATE_PARAMETERS
            and float(params.get("max_inertial_number", 0.0) or 0.0) > 0.0
            and not float(params.get("relaxation_time", 0.0) or 0.0) > 0.0
            and RATE_PARAMETERS[self.scenario][0] in params
        )

    def __call__(self, jobs: list[Job], progress=None):
        jobs = [
            # a common packing was cut flat when it was made: cutting it again would
            # remove another layer (measured, 8 × 4 mm: ~130 discs down to ~85)
            (dict(params, trim=0.0) if params.get("packing") and params.get("trim") else params, seed)
            for params, seed in jobs
        ]
        rate_name = RATE_PARAMETERS.get(self.scenario, ("", ""))[0]
        groups: dict[str, list[int]] = {}
        for k, (params, seed) in enumerate(jobs):
            key = _key(params, (rate_name,)) + f"|{seed}" if self._rate_free(params) else f"job {k}"
            groups.setdefault(key, []).append(k)
        leads = [min(g, key=lambda k: float(jobs[k][0][rate_name])) if len(g) > 1 else g[0] for g in groups.values()]
        out: list = [None] * len(jobs)
        self.errors: list[str | None] = [None] * len(jobs)  # why each None in the last call's answer is None
        used = self._run([jobs[k] for k in leads], leads, out, progress)
        rest = []
        for lead, g in zip(leads, groups.values()):
            for k in g:
                if k == lead:
                    continue
                # equal only if the slowest test was sped up past this one's nominal rate
                if used.get(lead, 0.0) > float(jobs[k][0][rate_name]) * (1.0 + 1e-4):
                    out[k], self.errors[k] = out[lead], self.errors[lead]
                else:
                    rest.append(k)
        if rest:
            self._run([jobs[k] for k in rest], rest, out, None)
        return out

    def _run(self, jobs: list[Job], index: list[int], out: list, progress) -> dict[int, float]:
        """Run ``jobs`` as one batch into ``out[index[i]]``; the rate each ran at, by index."""
        from .. import scenarios
        from ..scenarios import Case

        sc = scenarios.get(self.scenario)
        cases, where = [], []
        for k, (params, seed) in zip(index, jobs):
            try:
                cases.append(Case(f"j{k}", sc.validate(params), seed))
                where.append(k)
            except (ParamError, ValueError) as e:
                self.errors[k] = str(e)
        used: dict[int, float] = {}
        if not cases:
            return used
        from ..scenarios.parallel import run_split

        metric = RATE_PARAMETERS.get(self.scenario, ("", ""))[1]
        self.simulations += len(cases)
        for k, r in zip(where, run_split(self.scenario, cases, self.device, self.processes, progress)):
            self.particle_steps += int(r.metrics.get("particle_steps") or 0)
            # a failed run's rate counts too: a test it stands for would fail the same way
            used[k] = float((r.metrics or {}).get(metric) or 0.0)
            if r.status == "done":
                ss = r.series["stress_strain"]
                out[k] = (np.asarray(ss["strain"], float), np.asarray(ss["stress_Pa"], float))
            else:
                self.errors[k] = r.error
        return used


@dataclass
class _Test:
    test: MeasuredTest
    params: dict
    train: np.ndarray  # bool mask over the test's points
    held: np.ndarray
    held_out_test: bool
    rate: float  # strain rate [1/s] (nan if unknown)
    offset: float = 0.0
    """Stress [Pa] the simulated curve starts at whatever the modulus (a servo's or the seating
    stress): the staged search scales a curve about it (staged.scaled)."""
    beta: float | np.ndarray = 1.0
    """How the curve's rise above ``offset`` follows the modulus, (σ − offset) ∝ E_c^β [-]: 1
    for a law homogeneous in E_c (oedometric compression), near 0 where strength sets the
    curve (a biaxial cell past its first points); measured by staged.modulus_exponents."""


def relative_error(sim: np.ndarray | None, meas: np.ndarray, mask: np.ndarray) -> float:
    """RMS of (simulated - measured) over ``mask``, relative to the RMS measured stress [-]."""
    if not mask.any():
        return float("nan")
    if sim is None or not np.all(np.isfinite(sim[mask])):
        return FAILED_ERROR
    scale = math.sqrt(float(np.mean(meas[mask] ** 2))) or 1.0
    return math.sqrt(float(np.mean((sim[mask] - meas[mask]) ** 2))) / scale


def _combine(errors: list[float]) -> float:
    e = [x for x in errors if not math.isnan(x)]
    return math.sqrt(sum(x * x for x in e) / len(e)) if e else float("nan")


def _box_height(params: dict) -> float:
    """The compression box height [m] these parameters give (the scenario's default if unset)."""
    from .. import scenarios

    return float(params["height"]) if "height" in params else scenarios.get("compression").validate({})["height"]


def _test_params(t: MeasuredTest, fixed: dict, scenario: str = "compression") -> dict:
    p = dict(fixed)
    p.setdefault("max_inertial_number", 1e-3)  # quasi-static speed-up; relaxation times are rescaled with it
    c = dict(t.conditions)
    rate = c.pop("strain_rate", None)
    if scenario == "periodic":
        # the cell is strain-controlled: the rate is its own parameter, and a test's seating
        # stress is the cell's confining stress (the lateral servo's target in biaxial)
        if "seating_stress" in c:
            c["confining_stress"] = c.pop("seating_stress")
        for k in ("width", "height", "platen_speed"):
            c.pop(k, None)  # a walled specimen's conditions: the cell has none of them
        p.update(c)
        if rate is not None:
            p["strain_rate"] = rate
        emax = min(0.5, 1.02 * float(t.max_strain))
    else:
        p.update(c)
        if rate is not None and "platen_speed" not in c:
            p["platen_speed"] = rate * _box_height(p)
        emax = min(0.9, 1.02 * float(t.max_strain))
    p["max_strain"] = emax
    p["strain_increment"] = min(0.005, emax / 40.0)
    return p


def _rate(t: MeasuredTest, params: dict) -> float:
    if "strain_rate" in t.conditions:
        return float(t.conditions["strain_rate"])
    if "strain_rate" in params:
        return float(params["strain_rate"])
    if "platen_speed" in params:
        return float(params["platen_speed"]) / _box_height(params)
    return float("nan")


def _split(ms: MeasuredSet, options: DiagnosisOptions) -> list[_Test]:
    tests = [t.loading() for t in ms.tests]
    ids = [t.id for t in tests]
    for h in options.holdout:
        if h not in ids:
            raise ParamError("holdout", f"no test {h!r} in the measured data (tests: {', '.join(ids)})")
    out = []
    for t in tests:
        p = _test_params(t, options.fixed, options.scenario)
        out.append(_Test(t, p, np.zeros(len(t.strain), bool), np.zeros(len(t.strain), bool), False, _rate(t, p)))
    held_ids = set(options.holdout)
    if not held_ids and len(out) >= 3:
        rates = np.array([x.rate for x in out])
        order = np.argsort(rates) if np.all(np.isfinite(rates)) else np.arange(len(out))
        held_ids = {out[int(order[len(out) // 2])].test.id}
    for x in out:
        if x.test.id in held_ids:
            x.held_out_test = True
            x.held[:] = True
        elif held_ids and has_peak(x.test.stress):
            # its upper strains are the softening after its peak: a model fitted on the rise alone
            # would be asked to extrapolate the failure; the whole curve is fitted, and the
            # held-out test (whole, peak included) is the check
            x.train[:] = True
        else:
            upper = x.test.strain > TRAIN_STRAIN_FRACTION * x.test.max_strain
            x.train[:] = ~upper
            x.held[:] = upper
    return out


def has_peak(stress: np.ndarray) -> bool:
    """Whether a curve falls below (1 − SOFTENING) of its largest stress after it (a peak, not
    the end): the softening rule of a bonded specimen's failure (scenarios.compression)."""
    from ..scenarios.compression import SOFTENING

    s = np.asarray(stress, dtype=float)
    if len(s) < 3:
        return False
    k = int(np.argmax(s))
    return 0 < k < len(s) - 1 and s[k] > 0 and float(s[k:].min()) <= (1.0 - SOFTENING) * float(s[k])


def _lhs(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    u = (np.argsort(rng.random((n, d)), axis=0) + rng.random((n, d))) / n
    return u


def _weights(err: np.ndarray, target_ess: float) -> np.ndarray:
    """Likelihood weights exp(-(e² - e_min²)/(2h²)) with h chosen for the target effective sample size."""
    e2 = err**2 - np.min(err**2)
    if np.all(e2 == 0):
        return np.full(len(err), 1.0 / len(err))
    lo, hi = 1e-12, 1e3
    for _ in range(100):
        h = math.sqrt(lo * hi)
        w = np.exp(-e2 / (2 * h * h))
        w /= w.sum()
        ess = 1.0 / np.sum(w * w)
        if ess < target_ess:
            lo = h
        else:
            hi = h
    return w


class _Calibration:
    """Samples, errors and posterior of one model."""

    def __init__(self, model: Model, n_samples: int, rng: np.random.Generator):
        self.model, self.n, self.rng = model, n_samples, rng
        self.u: list[np.ndarray] = []
        self.train: list[float] = []
        # stress scales nearly ∝ E_c: each sample also says where its best-scaled copy sits
        # (modulus × c*, c* the least-squares scale of its curves); the search works on these
        self.u_scaled: list[np.ndarray] = []
        self.train_scaled: list[float] = []
        self.held: list[float] = []
        self.curves: list[list[np.ndarray | None]] = []
        self.spread: list[float] = []  # packing-to-packing spread of each sample's curves [-]
        self.embedded: list[bool] = []  # a baseline sample reused at this model's null (not simulated again)

    @property
    def d(self) -> int:
        return len(self.model.dims)

    def add(self, u: np.ndarray, curves: list, tests: list[_Test], embedded: bool = False) -> None:
        self.embedded.append(embedded)
        self.u.append(np.asarray(u, float))
        self.curves.append(curves)
        self.train.append(_combine([relative_error(cv, x.test.stress, x.train) for cv, x in zip(curves, tests)]))
        self.held.append(_combine([relative_error(cv, x.test.stress, x.held) for cv, x in zip(curves, tests)]))
        us, es = np.asarray(u, float).copy(), self.train[-1]
        j = next((k for k, d in enumerate(self.model.dims) if d.name == "modulus"), None)
        if j is not None and all(cv is not None for cv in curves):
            num = den = 0.0
            for cv, x in zip(curves, tests):
                m = x.train & np.isfinite(cv)
                if m.any():
                    w = 1.0 / (float(np.mean(x.test.stress[m] ** 2)) or 1.0)
                    num += w * float(cv[m] @ x.test.stress[m]) / m.sum()
                    den += w * float(cv[m] @ cv[m]) / m.sum()
            if num > 0 and den > 0:
                c = num / den
                dim = self.model.dims[j]
                us[j] = dim.to_unit(min(max(dim.from_unit(us[j]) * c, dim.low), dim.high))
                es = _combine([relative_error(c * cv, x.test.stress, x.train) for cv, x in zip(curves, tests)])
        self.u_scaled.append(us)
        self.train_scaled.append(es)

    def propose(self, iteration: int) -> np.ndarray:
        if iteration == 0 or not self.u:
            return _lhs(self.rng, self.n, self.d)
        U = np.array(self.u + self.u_scaled)
        E = np.array(self.train + self.train_scaled)
        w = _weights(E, max(2.0, self.n / 4))
        mean = w @ U
        cov = (U - mean).T @ ((U - mean) * w[:, None]) + 1e-4 * np.eye(self.d)
        # a quarter of every iteration keeps exploring the whole box, so that a second
        # basin is not lost once the filter has settled on the first
        n_explore = max(1, self.n // 4)
        n_local = self.n - 1 - n_explore
        centres = U[self.rng.choice(len(U), size=n_local, p=w)]
        new = np.vstack(
            [
                centres + self.rng.multivariate_normal(np.zeros(self.d), 0.5 * cov, size=n_local),
                _lhs(self.rng, n_explore, self.d),
            ]
        )
        best = U[int(np.argmin(E))]
        guess = self._surrogate_minimum(U, E)
        if guess is None:
            guess = best + 0.25 * self.rng.multivariate_normal(np.zeros(self.d), cov)
        return np.clip(np.vstack([guess[None, :], new]), 0.0, 1.0)

    def _surrogate_minimum(self, U: np.ndarray, E: np.ndarray) -> np.ndarray | None:
        """Minimum of a quadratic fitted to e² over the best samples (None if it has none).

        The filter finds the basin; the quadratic walks to its bottom in one step, which
        a few dozen samples of a random search would not.
        """
        e2 = E**2
        d = self.d
        n_terms = 1 + d + d * (d + 1) // 2
        k = min(len(U), max(2 * n_terms, 6))
        if k < n_terms + 1:
            return None
        best = U[int(np.argmin(e2))]
        sel = np.argsort(np.sum((U - best) ** 2, axis=1))[:k]  # the best sample's neighbourhood: one basin
        X = U[sel]
        cols = [np.ones(k)] + [X[:, i] for i in range(d)] + [X[:, i] * X[:, j] for i in range(d) for j in range(i, d)]
        coef, *_ = np.linalg.lstsq(np.column_stack(cols), e2[sel], rcond=None)
        g = coef[1 : 1 + d]
        H = np.zeros((d, d))
        q = 1 + d
        for i in range(d):
            for j in range(i, d):
                H[i, j] += coef[q] * (2.0 if i == j else 1.0)
                if i != j:
                    H[j, i] += coef[q]
                q += 1
        try:
            if np.any(np.linalg.eigvalsh(H) <= 0):
                return None
            x = np.linalg.solve(H, -g)
        except np.linalg.LinAlgError:
            return None
        lo, hi = X.min(axis=0), X.max(axis=0)
        span = np.maximum(hi - lo, 1e-3)
        return np.clip(x, lo - 0.5 * span, hi + 0.5 * span)

    def params(self, u: np.ndarray) -> dict:
        p = dict(self.model.fixed)
        for dim, x in zip(self.model.dims, u):
            p[dim.name] = dim.from_unit(float(x))
        return tie(p)

    def best(self) -> int:
        return int(np.argmin(self.train))

    def intervals(self, n_eff: float) -> dict[str, list[float]]:
        """90 % intervals from the samples (the modulus-scaled copies included) weighted by the likelihood.

        Weights exp(-Δχ²/2), Δχ² = n_eff (e² − e²_min)/e²_min: the residual variance at the best
        sample (measurement noise, misfit and the measured specimen's own packing deviation) as
        the noise; the 5th and 95th weighted percentiles of each parameter.
        """
        U = np.array(self.u + self.u_scaled)
        E2 = np.array(self.train + self.train_scaled) ** 2
        e2min = max(float(np.min(E2)), 1e-12)
        w = np.exp(-0.5 * n_eff * (E2 - e2min) / e2min)
        w /= w.sum()
        out = {}
        for j, dim in enumerate(self.model.dims):
            vals = np.array([dim.from_unit(float(x)) for x in U[:, j]])
            order = np.argsort(vals)
            cw = np.cumsum(w[order])
            out[dim.name] = [float(np.interp(0.05, cw, vals[order])), float(np.interp(0.95, cw, vals[order]))]
        return out

    def summary(self) -> dict:
        k = self.best()
        U = np.array(self.u)
        w = _weights(np.array(self.train), max(2.0, self.n / 4))
        best = self.params(U[k])
        if self.embedded[k]:
            best.update(self.model.null)
        unc = {}
        for j, dim in enumerate(self.model.dims):
            vals = np.array([dim.from_unit(float(x)) for x in U[:, j]])
            if dim.log:
                lv = np.log(vals)
                m = float(w @ lv)
                s = math.sqrt(max(float(w @ (lv - m) ** 2), 0.0))
                unc[dim.name] = {
                    "mean": math.exp(m),
                    "low": math.exp(m - s),
                    "high": math.exp(m + s),
                    "relative_std": math.expm1(s),
                }
            else:
                m = float(w @ vals)
                s = math.sqrt(max(float(w @ (vals - m) ** 2), 0.0))
                unc[dim.name] = {"mean": m, "low": m - s, "high": m + s, "std": s}
        return {
            "parameters": tie({d.name: best[d.name] for d in self.model.dims} | dict(self.model.fixed)),
            "uncertainty": unc,
            "train_error": self.train[k],
            "heldout_error": self.held[k],
            "samples": len(U) - sum(self.embedded),
            "baseline_samples_reused": sum(self.embedded),
            "best_is_baseline": bool(self.embedded[k]),
        }


def _effective_points(residuals: list[np.ndarray]) -> float:
    """Independent points in correlated residual series: n / (1 + 2 Σ ρ_k), summed over tests."""
    total = 0.0
    for r in residuals:
        n = len(r)
        if n < 3:
            total += n
            continue
        r = r - r.mean()
        var = float(r @ r)
        tau = 1.0
        if var > 0:
            for k in range(1, n // 2):
                rho = float(r[:-k] @ r[k:]) / var
                if rho <= 0:
                    break
                tau += 2 * rho
        total += n / tau
    return max(total, 2.0)


def _bic(err: float, n_eff: float, k: int) -> float:
    return n_eff * math.log(max(err, 1e-12) ** 2) + k * math.log(n_eff)


def _patterns(tests: list[_Test], base_curves: list[np.ndarray | None]) -> list[dict]:
    """Named shapes of the baseline's misfit, each with its evidence."""
    out = []
    rel = []
    for x, sim in zip(tests, base_curves):
        m = x.test.stress
        scale = math.sqrt(float(np.mean(m**2))) or 1.0
        rel.append(None if sim is None else (m - sim) / scale)
    # trend of the residual over the upper half of each test's strain range
    trends = []
    for x, r in zip(tests, rel):
        if r is None:
            continue
        e = x.test.strain
        upper = e >= 0.5 * e.max()
        if upper.sum() >= 3:
            slope = np.polyfit(e[upper], r[upper], 1)[0]
            trends.append((x.test.id, float(slope * (e.max() - 0.5 * e.max()))))
    if trends:
        ups = [t for t in trends if t[1] > 0.05]
        downs = [t for t in trends if t[1] < -0.05]
        text = ", ".join(f"{i}: {v:+.1%}" for i, v in trends)
        out.append(
            {
                "name": "stiffening_at_large_strain",
                "detected": len(ups) > len(trends) / 2,
                "evidence": f"measured minus baseline over the upper half of the strain range changes by (per test, of the RMS stress) {text}",
            }
        )
        out.append(
            {
                "name": "softening_at_large_strain",
                "detected": len(downs) > len(trends) / 2,
                "evidence": f"same trend, read the other way: {text}",
            }
        )
    # rate dependence: mean residual per test against log strain rate
    rates = np.array([x.rate for x in tests])
    means = np.array([np.mean(r) if r is not None else np.nan for r in rel])
    ok = np.isfinite(rates) & np.isfinite(means) & (rates > 0)
    if ok.sum() >= 2 and len(set(np.round(np.log10(rates[ok]), 3))) >= 2:
        lr = np.log10(rates[ok])
        c = (
            float(np.corrcoef(lr, means[ok])[0, 1])
            if ok.sum() > 2
            else float(np.sign((means[ok][1] - means[ok][0]) * (lr[1] - lr[0])))
        )
        spread = float(means[ok].max() - means[ok].min())
        detail = ", ".join(f"{x.test.id} ({x.rate:.3g}/s): {mm:+.1%}" for x, mm, o in zip(tests, means, ok) if o)
        out.append(
            {
                "name": "rate_dependence_between_tests",
                "detected": abs(c) >= 0.8 and spread >= 0.05,
                "evidence": f"mean residual per test {detail}; correlation with log rate {c:+.2f}, spread {spread:.1%}",
            }
        )
    # toe: measured softer than the model at the start of loading
    toes = []
    for x, r in zip(tests, rel):
        if r is None:
            continue
        e = x.test.strain
        first = e <= 0.15 * e.max()
        if first.sum() >= 2:
            toes.append((x.test.id, float(np.mean(r[first]))))
    if toes:
        out.append(
            {
                "name": "toe_region",
                "detected": all(v < -0.05 for _, v in toes),
                "evidence": "mean residual over the first 15 % of strain: "
                + ", ".join(f"{i}: {v:+.1%}" for i, v in toes),
            }
        )
    # softening after a peak
    soft = []
    for x, sim in zip(tests, base_curves):
        m = x.test.stress
        k = int(np.argmax(m))
        if k < 0.9 * len(m) and m[k] > 0:
            drop = float((m[k] - m[-1]) / m[k])
            sdrop = float((sim[k] - sim[-1]) / sim[k]) if sim is not None and sim[k] > 0 else float("nan")
            soft.append((x.test.id, drop, sdrop))
    if soft:
        out.append(
            {
                "name": "softening_after_peak",
                "detected": any(d > 0.05 and not (sd >= 0.5 * d) for _, d, sd in soft),
                "evidence": "; ".join(
                    f"{i}: measured drops {d:.1%} after its peak, baseline {sd:.1%}" for i, d, sd in soft
                ),
            }
        )
    # level: the baseline cannot match the overall stress level
    allr = np.concatenate([r for r in rel if r is not None]) if any(r is not None for r in rel) else np.zeros(0)
    if len(allr):
        out.append(
            {
                "name": "level_offset",
                "detected": abs(float(allr.mean())) > 0.05,
                "evidence": f"mean residual over all points {float(allr.mean()):+.1%} of the RMS stress",
            }
        )
    return out


def _unloading_patterns(ms: MeasuredSet) -> list[dict]:
    out = []
    for t in ms.tests:
        unload = t.path == "unloading"
        if unload.any() and (~unload).sum() >= 3:
            load_e, load_s = t.strain[~unload], t.stress[~unload]
            ue, us = t.strain[unload], t.stress[unload]
            below = float(np.mean(np.interp(ue, load_e, load_s) - us)) / (float(np.sqrt(np.mean(load_s**2))) or 1.0)
            out.append(
                {
                    "name": "hysteresis_on_unloading",
                    "detected": below > 0.05,
                    "test": t.id,
                    "evidence": f"test {t.id}: unloading runs {below:.1%} (of the RMS stress) below loading; the compression scenario simulates loading only, so no candidate here can address it",
                }
            )
    return out


def packing_noise(spread: float, n_packings: int) -> float:
    """The packing noise of a verified error [-]: one packing's ``spread`` over sqrt(n_packings),
    since the error is that of the mean curve over ``n_packings`` packings."""
    return spread / math.sqrt(n_packings)


def justification(base_error: float, cand_error: float, delta_bic: float, spread: float, n_packings: int) -> dict:
    """Whether a candidate earns its place: ΔBIC ≥ MIN_DELTA_BIC, relative held-out gain ≥
    MIN_HELDOUT_GAIN, and an absolute gain above the packing noise of the verified errors.

    Both held-out errors are of mean curves over the same ``n_packings`` verification
    packings, so each moves with the choice of packings by ``spread``/sqrt(n_packings); the
    measured specimen's own packing (one more packing) is the same for both and drops out
    of the difference. (The spread itself let a scattering wrong baseline veto the true
    cause: seed law on 8 × 4 mm specimens, spread 0.51, the true law's gain 0.38, lower
    on both verification packings, 0.23 → 0.14 and 0.89 → 0.26.)
    """
    gain = (base_error - cand_error) / base_error if base_error > 0 else 0.0
    noise = packing_noise(spread, n_packings)
    beats = not math.isfinite(noise) or base_error - cand_error > noise
    return {
        "heldout_gain": gain,
        "packing_noise": noise,
        "beats_packing_noise": bool(beats),
        "justified": bool(delta_bic >= MIN_DELTA_BIC and gain >= MIN_HELDOUT_GAIN and beats),
    }


def _packing_spread(runs, strain: np.ndarray, meas: np.ndarray) -> float:
    """RMS deviation of one packing's curve from the mean over packings, relative to the RMS measured stress [-].

    The floor of any model's error: the measured specimen is one more packing.
    """
    vals = [np.interp(strain, r[0], r[1], right=np.nan) for r in runs if r is not None and len(r[0]) >= 2]
    if len(vals) < 2:
        return float("nan")
    v = np.array(vals)
    ok = np.all(np.isfinite(v), axis=0)
    if not ok.any():
        return float("nan")
    dev = v[:, ok] - v[:, ok].mean(axis=0)
    scale = math.sqrt(float(np.mean(meas[ok] ** 2))) or 1.0
    return math.sqrt(float(np.mean(dev**2)) * len(vals) / (len(vals) - 1)) / scale


def _sim_curve(runs: list[tuple[np.ndarray, np.ndarray] | None], strain: np.ndarray) -> np.ndarray | None:
    """Mean over packings of the simulated stress at the measured strains (nan beyond a run's end)."""
    vals = []
    for r in runs:
        if r is None or len(r[0]) < 2:
            continue
        e, s = r
        v = np.interp(strain, e, s, right=np.nan)
        vals.append(v)
    if not vals:
        return None
    return np.mean(vals, axis=0)


def _curves_from(runs: list, k: int, tests: list[_Test], n_seeds: int) -> tuple[list, list, int]:
    """One sample's mean curve and packing spread per test, from ``runs[k:]`` (``n_seeds`` runs a test); the next k."""
    curves, spreads = [], []
    for x in tests:
        curves.append(_sim_curve(runs[k : k + n_seeds], x.test.strain))
        spreads.append(_packing_spread(runs[k : k + n_seeds], x.test.strain, x.test.stress))
        k += n_seeds
    return curves, spreads, k


def tests_summary(tests: list[_Test]) -> list[dict]:
    """diagnosis.json's ``tests``: each test's conditions, rate and split."""
    return [
        {
            "id": x.test.id,
            "conditions": x.test.conditions,
            "strain_rate_per_s": x.rate if np.isfinite(x.rate) else None,
            "held_out_test": x.held_out_test,
            "train_points": int(x.train.sum()),
            "heldout_points": int(x.held.sum()),
        }
        for x in tests
    ]


def curves_summary(tests: list[_Test], base_curves: list, ext_curves: list) -> list[dict]:
    """diagnosis.json's ``curves``: measured, baseline and extended stress at the measured strains (None: no value)."""

    def listed(c, x):
        if c is None:
            return [None] * len(x.test.strain)
        return [None if not np.isfinite(v) else float(v) for v in c]

    return [
        {
            "test_id": x.test.id,
            "strain": x.test.strain.tolist(),
            "measured_Pa": x.test.stress.tolist(),
            "baseline_Pa": listed(b, x),
            "extended_Pa": listed(e, x),
            "held_out": x.held.tolist(),
        }
        for x, b, e in zip(tests, base_curves, ext_curves)
    ]


def run_diagnosis(
    measured: MeasuredSet,
    options: DiagnosisOptions,
    device: str = "cpu",
    progress=None,
    simulate: Simulate | None = None,
    partial: Callable[[dict], None] | None = None,
) -> dict:
    """The whole analysis by the iterative filter; returns diagnosis.json's content (see the module docstring).

    ``partial`` is the staged strategy's (gelsweep.engine.diagnosis.staged); this one ignores it.
    """
    t_start = time.perf_counter()
    options.check()
    sim = simulate or EngineSimulator(options.scenario, device)
    tests = _split(measured, options)
    baseline_dims = [Dimension(n, lo, hi, log=hi / lo > 10) for n, (lo, hi) in options.calibrate.items()]
    durations = [float(x.test.max_strain / x.rate) for x in tests if np.isfinite(x.rate) and x.rate > 0] or [1.0]
    scale = {
        "durations_s": durations,
        "stress_Pa": max(float(x.test.stress.max()) for x in tests),
        "radius_m": float(np.mean([x.params.get("radius", 0.2e-3) for x in tests])),
    }
    names = options.candidate_names()
    from .. import scenarios

    base_params = scenarios.get(options.scenario).validate(dict(options.fixed))  # with the scenario's defaults
    models = [Model("baseline", "the model as given", baseline_dims)] + [
        candidate_space(n, baseline_dims, base_params, scale) for n in names
    ]
    cals = [
        _Calibration(m, options.samples, np.random.default_rng([options.seed_offset, zlib.crc32(m.name.encode())]))
        for m in models
    ]
    seeds = [options.seed_offset + q for q in range(options.seeds)]
    n_sims = 0
    # common packings: made once per (test, seed) at the middle of the calibration box, so
    # that a sample's error changes with its parameters and not with a re-made packing
    tmp = tempfile.TemporaryDirectory(prefix="gelsweep-packings-")
    packings = None
    ref = {d.name: d.from_unit(0.5) for d in baseline_dims}

    def common_packings(which):
        try:
            return sim.make_packings([dict(x.params, **ref) for x in tests], which, tmp.name)
        except RuntimeError as e:
            at = ", ".join(f"{k} = {v:.4g}" for k, v in ref.items())
            raise RuntimeError(
                f"{e}; the common packings are made at the middle of the calibration box ({at}): "
                "narrow the box to values that can carry the specimen's weight"
            ) from e

    if hasattr(sim, "make_packings") and getattr(sim, "has_packings", True):
        packings = common_packings(seeds)
    base = cals[0]
    for it in range(options.iterations):
        proposals = [c.propose(it) for c in cals]
        jobs: list[Job] = []
        for c, U in zip(cals, proposals):
            for u in U:
                mp = c.params(u)
                for ti, x in enumerate(tests):
                    p = dict(x.params)
                    p.update(mp)
                    for si, s in enumerate(seeds):
                        q = dict(p, packing=packings[ti][si]) if packings else p
                        jobs.append((q, s))

        def report(frac, msg, it=it):
            if progress:
                progress((it + frac) / (options.iterations + 1), f"iteration {it + 1}/{options.iterations}: {msg}")

        runs = sim(jobs, report)
        n_sims += len(jobs)
        k = 0
        for c, U in zip(cals, proposals):
            for u in U:
                curves, spreads, k = _curves_from(runs, k, tests, len(seeds))
                c.add(u, curves, tests)
                c.spread.append(_combine(spreads))
        # a nested candidate contains the baseline (its added parameter at the null value):
        # the baseline's samples are its samples too, so it never fits worse than the baseline
        # only because its own search missed the baseline's optimum
        n_new = len(proposals[0])
        for c in cals[1:]:
            if c.model.null is None:
                continue
            for q in range(len(base.u) - n_new, len(base.u)):
                c.add(np.append(base.u[q], c.model.null_unit), base.curves[q], tests, embedded=True)
                c.spread.append(base.spread[q])
    # verification: every model's best parameters once more, on packings the calibration never
    # used. The best of many noisy samples looks better than it is (more so for a model with
    # more room to fit the noise); on fresh packings, common to all models, the comparison is
    # fair, and with at least two of them the packing noise is always measured.
    vseeds = [options.seed_offset + options.seeds + q for q in range(max(options.verify_seeds, options.seeds))]
    vpack = common_packings(vseeds) if packings else None
    jobs = []
    owners = []
    for c in cals:
        kc = c.best()
        if c.embedded[kc]:
            continue  # the baseline's own best: verified as the baseline
        mp = c.params(c.u[kc])
        owners.append(c)
        for ti, x in enumerate(tests):
            for si, sd in enumerate(vseeds):
                q = dict(x.params)
                q.update(mp)
                jobs.append((dict(q, packing=vpack[ti][si]) if vpack else q, sd))
    if progress:
        progress(options.iterations / (options.iterations + 1), "verifying each model's best on fresh packings")
    runs = sim(jobs, None)
    n_sims += len(jobs)
    tmp.cleanup()
    verified = {}
    k = 0
    nv = len(vseeds)
    for c in owners:
        k0 = k
        curves, spreads, k = _curves_from(runs, k, tests, nv)
        # each verification packing alone as well: the models share these packings, so the
        # per-packing differences between two models show how much of a gain the packing makes
        per_packing = [
            _combine(
                [
                    relative_error(_sim_curve([runs[k0 + ti * nv + si]], x.test.strain), x.test.stress, x.held)
                    for ti, x in enumerate(tests)
                ]
            )
            for si in range(nv)
        ]
        verified[c.model.name] = {
            "curves": curves,
            "train_error": _combine([relative_error(cv, x.test.stress, x.train) for cv, x in zip(curves, tests)]),
            "heldout_error": _combine([relative_error(cv, x.test.stress, x.held) for cv, x in zip(curves, tests)]),
            "heldout_error_per_packing": per_packing,
            "packing_spread": _combine(spreads),
        }
    for c in cals:
        if c.model.name not in verified:
            verified[c.model.name] = verified[base.model.name]
    kb = base.best()
    vb = verified[base.model.name]
    base_curves = vb["curves"]
    # correlation of residuals measured on the best-fitting model: a model that misses
    # systematically has correlated residuals, which would understate the independent points
    best_v = min(verified.values(), key=lambda v: v["train_error"])
    residuals = []
    for cv, x in zip(best_v["curves"], tests):
        if cv is not None and x.train.any():
            residuals.append(
                (x.test.stress - cv)[x.train] / (math.sqrt(float(np.mean(x.test.stress[x.train] ** 2))) or 1.0)
            )
    n_eff = _effective_points(residuals)

    def verified_summary(c):
        s = c.summary()
        s["intervals"] = c.intervals(n_eff)
        v = verified[c.model.name]
        s["calibration_train_error"], s["calibration_heldout_error"] = s["train_error"], s["heldout_error"]
        s["train_error"], s["heldout_error"] = v["train_error"], v["heldout_error"]
        s["heldout_error_per_packing"] = v["heldout_error_per_packing"]
        return s

    bsum = verified_summary(base)
    bsum["packing_spread"] = vb["packing_spread"]
    bsum["calibration_packing_spread"] = base.spread[kb]
    bsum["bic"] = _bic(bsum["train_error"], n_eff, base.d)
    candidates = []
    for c in cals[1:]:
        s = verified_summary(c)
        s["name"] = c.model.name
        s["mechanism"] = c.model.mechanism
        s["added"] = list(c.model.added)
        s["bic"] = _bic(s["train_error"], n_eff, c.d)
        s["delta_bic"] = bsum["bic"] - s["bic"]
        verdict = justification(bsum["heldout_error"], s["heldout_error"], s["delta_bic"], bsum["packing_spread"], nv)
        s["heldout_gain"], s["beats_packing_noise"], s["justified"] = (
            verdict["heldout_gain"],
            verdict["beats_packing_noise"],
            verdict["justified"],
        )
        candidates.append(s)
    justified = [c for c in candidates if c["justified"]]
    cause = max(justified, key=lambda c: c["heldout_gain"]) if justified else None
    ext_curves = verified[cause["name"]]["curves"] if cause else base_curves
    curves = curves_summary(tests, base_curves, ext_curves)
    return {
        "cause": cause["name"] if cause else None,
        "mechanism": cause["mechanism"] if cause else None,
        "parameters": cause["parameters"] if cause else {},
        "intervals": cause["intervals"] if cause else bsum["intervals"],
        "baseline_error": bsum["heldout_error"],
        "extended_error": cause["heldout_error"] if cause else bsum["heldout_error"],
        "heldout_gain": cause["heldout_gain"] if cause else 0.0,
        "candidates": candidates,
        "baseline": bsum,
        "patterns": _patterns(tests, base_curves) + _unloading_patterns(measured),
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
        },
        "options": options.to_json(),
        "simulations": n_sims,
        "wall_time_s": time.perf_counter() - t_start,
    }
