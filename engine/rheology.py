"""Flow curves of an extruded ink: the Herschel-Bulkley fit and its intervals.

A yield-stress ink pushed through a needle needs a pressure P_y before it flows at all,
and more the faster it flows. The Herschel-Bulkley form

    P = P_y + K Q^n

(yield pressure P_y [Pa], consistency K [Pa·(s/m³)^n], flow index n [-]; Q the volume
flow rate [m³/s]) is fitted to the piston pressure against the flow rate by
``scipy.optimize.curve_fit`` (trust-region least squares with bounds P_y, K >= 0,
0 < n <= 3). scipy is used, not a hand-written Gauss-Newton, because its bounded solver
and covariance estimate are tested and the fit has a bound-active case (P_y -> 0) that
a plain solver gets wrong. Intervals: from the fit's covariance (Student t at N - 3
degrees of freedom, 95 %) and, when the points come from several packing seeds, a
bootstrap over the seeds (whole curves resampled, 2.5-97.5 percentiles).

The same form in the wall variables of a planar slot (the 2D needle: width d, length L,
disc thickness t) is τ_w = τ_y + K_τ γ̇_a^n with τ_w = P d/(2L) (force balance on the
needle's contents) and γ̇_a = 6 Q/(t d²) (the apparent, Newtonian, wall shear rate of a
slot), so τ_y = P_y d/(2L), K_τ = K (d/(2L)) (t d²/6)^n and n is unchanged:
:func:`slot_wall_form` converts. It holds only where the pressure is spent on wall shear
in the needle; docs/extrusion.md says why the scenario reports the pressure form.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["herschel_bulkley", "fit_herschel_bulkley", "bootstrap_herschel_bulkley", "slot_wall_form"]

N_MAX = 3.0  # largest flow index admitted by the fit [-]: inks are shear-thinning (n < 1) or mildly thickening


def herschel_bulkley(q, p_y: float, k: float, n: float):
    """P = P_y + K Q^n [Pa] at flow rate ``q`` [m³/s] (array or scalar)."""
    return p_y + k * np.power(q, n)


def _initial_guess(q: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    # P_y below the lowest pressure; n from the log-slope of the excess over it
    p_y = 0.5 * float(p.min())
    ex = np.maximum(p - p_y, 1e-12 * max(float(p.max()), 1e-30))
    if len(q) >= 2 and q.max() > q.min():
        n = float(np.clip(np.polyfit(np.log(q), np.log(ex), 1)[0], 0.05, N_MAX))
    else:
        n = 0.5
    k = float(np.exp(np.mean(np.log(ex) - n * np.log(q))))
    return p_y, k, n


def fit_herschel_bulkley(q, p, confidence: float = 0.95) -> dict:
    """Least-squares Herschel-Bulkley fit of pressure ``p`` [Pa] against flow rate ``q`` [m³/s].

    Returns ``yield_pressure_Pa``, ``consistency``, ``flow_index`` with their standard
    errors (``*_se``) and ``confidence`` intervals (``*_lo``, ``*_hi``), ``rmse_Pa`` and
    ``points``. Q is scaled by its largest value inside the fit (K Q^n = K' (Q/Q_max)^n),
    so that K, which spans tens of decades in SI units, is well conditioned.
    """
    from scipy import optimize, stats

    q = np.asarray(q, dtype=float)
    p = np.asarray(p, dtype=float)
    ok = np.isfinite(q) & np.isfinite(p) & (q > 0)
    q, p = q[ok], p[ok]
    if len(q) < 4 or len(np.unique(q)) < 3:
        raise ValueError(f"a Herschel-Bulkley fit needs at least 4 points at 3 flow rates; got {len(q)}")
    qs = float(q.max())
    x = q / qs
    p_y0, k0, n0 = _initial_guess(x, p)
    popt, pcov = optimize.curve_fit(
        herschel_bulkley,
        x,
        p,
        p0=(min(max(p_y0, 0.0), float(p.max())), max(k0, 1e-30), n0),
        bounds=([0.0, 0.0, 1e-3], [np.inf, np.inf, N_MAX]),
        maxfev=20000,
    )
    p_y, k_s, n = (float(v) for v in popt)
    se = np.sqrt(np.clip(np.diag(pcov), 0.0, np.inf))
    dof = max(1, len(q) - 3)
    tq = float(stats.t.ppf(0.5 + 0.5 * confidence, dof))
    # back to SI: K = K' / Q_max^n; its standard error from d ln K = d ln K' - ln(Q_max) dn
    k = k_s / qs**n
    cov_lnk = pcov[1, 1] / k_s**2 + math.log(qs) ** 2 * pcov[2, 2] - 2.0 * math.log(qs) * pcov[1, 2] / k_s
    se_lnk = math.sqrt(max(cov_lnk, 0.0)) if k_s > 0 else math.nan
    resid = p - herschel_bulkley(x, p_y, k_s, n)
    return {
        "yield_pressure_Pa": p_y,
        "yield_pressure_se_Pa": float(se[0]),
        "yield_pressure_lo_Pa": p_y - tq * float(se[0]),
        "yield_pressure_hi_Pa": p_y + tq * float(se[0]),
        "consistency": k,
        "consistency_unit": f"Pa·(s/m³)^{n:.3g}",
        # K is positive and its error is multiplicative: the interval is symmetric in ln K
        "consistency_lo": k * math.exp(-tq * se_lnk),
        "consistency_hi": k * math.exp(tq * se_lnk),
        "consistency_at_max_rate_Pa": k_s,
        "consistency_at_max_rate_se_Pa": float(se[1]),
        "max_flow_rate_m3_per_s": qs,
        "flow_index": n,
        "flow_index_se": float(se[2]),
        "flow_index_lo": n - tq * float(se[2]),
        "flow_index_hi": n + tq * float(se[2]),
        "confidence": confidence,
        "rmse_Pa": float(np.sqrt(np.mean(resid**2))),
        "points": int(len(q)),
    }


def bootstrap_herschel_bulkley(curves: list[tuple], n_boot: int = 400, seed: int = 0, confidence: float = 0.95) -> dict:
    """Percentile intervals of P_y, K, n from resampling whole per-seed curves with replacement.

    ``curves``: one (q, p) pair of arrays per packing seed. Resamples whose fit fails (too few
    distinct rates) are skipped and counted.
    """
    rng = np.random.default_rng(seed)
    m = len(curves)
    if m < 2:
        raise ValueError("a bootstrap over seeds needs at least 2 seeds")
    draws = []
    failed = 0
    for _ in range(n_boot):
        pick = rng.integers(0, m, m)
        q = np.concatenate([np.asarray(curves[i][0], float) for i in pick])
        p = np.concatenate([np.asarray(curves[i][1], float) for i in pick])
        try:
            f = fit_herschel_bulkley(q, p)
        except (ValueError, RuntimeError):
            failed += 1
            continue
        draws.append((f["yield_pressure_Pa"], f["consistency"], f["flow_index"]))
    d = np.array(draws, dtype=float)
    a = 100.0 * (0.5 - 0.5 * confidence)
    out = {"resamples": int(len(d)), "failed_resamples": failed, "confidence": confidence}
    for j, name in enumerate(("yield_pressure_Pa", "consistency", "flow_index")):
        lo, hi = np.percentile(d[:, j], [a, 100.0 - a]) if len(d) else (math.nan, math.nan)
        out[f"{name}_lo"], out[f"{name}_hi"] = float(lo), float(hi)
    return out


def slot_wall_form(fit: dict, d: float, length: float, thickness: float) -> dict:
    """The pressure fit in the wall variables of a slot of width ``d``, length ``length`` and depth ``thickness`` [m].

    τ_y = P_y d/(2L) [Pa], K_τ = K (d/(2L)) (t d²/6)^n [Pa·s^n], n unchanged.
    """
    a = d / (2.0 * length)
    n = fit["flow_index"]
    return {
        "yield_stress_Pa": fit["yield_pressure_Pa"] * a,
        "yield_stress_lo_Pa": fit["yield_pressure_lo_Pa"] * a,
        "yield_stress_hi_Pa": fit["yield_pressure_hi_Pa"] * a,
        "consistency_Pa_s_n": fit["consistency"] * a * (thickness * d * d / 6.0) ** n,
        "flow_index": n,
    }
