"""What the model cannot follow, said plainly: the measured range a model can simulate.

A measured curve may run past what the engine can simulate: a strain beyond the contact
law's range (the linear law's contacts overlap past half a radius beyond the modulus fit's
0.1; Tatara's law holds to about 0.6, docs/large-strain.md), or a stress none of the
simulated samples reaches. Rather than simulate every sample into a failure (whose error is
then the same large number for all of them), the diagnosis fits each test up to the
largest strain a model it tries can follow, and says what it left out and why; after the
run it says where the simulations fell short of the measured stress or failed outright.

The notes are ``{"test_id", "kind", "message"}`` dicts, in diagnosis.json's ``limits``, in
report.md under "What the model cannot follow" and on the CLI.
"""

from __future__ import annotations

import numpy as np

from ..params import ParamError
from .measured import MeasuredSet, MeasuredTest

__all__ = [
    "strain_reach",
    "simulated_to",
    "fit_within_reach",
    "unreached",
    "limits_markdown",
    "MIN_POINTS",
    "STRESS_SHORTFALL",
]

MIN_POINTS = 3  # a fitted test needs at least 3 loading points (as the loaders require)
STRESS_SHORTFALL = 0.5  # a simulated curve whose largest stress is below half the measured one's cannot reach it

# the largest strain each contact law follows, and why (docs/large-strain.md)
_REACH = {
    "linear": (
        0.1,
        "the linear contact law's range: beyond the modulus fit's 0.1 a confined specimen's contacts overlap "
        "towards half a radius and the world fails (runaway overlap); contact_law=tatara follows to 0.6",
    ),
    "tatara": (
        0.6,
        "the tatara law's range: at 0.6 strain the most squeezed grains are at about 60 % compression, "
        "the end of Tatara's relation",
    ),
}
_LARGE_STRAIN_CANDIDATES = ("large_deformation",)  # candidates that switch to contact_law=tatara

# the strain past which a model of the law is not simulated at all (the staged search): every
# confined specimen measured under the linear law had failed by 0.18 (frictionless; 0.09
# frictional), so past 0.2 a simulation would only fail; Tatara's law ends at its range
_SIMULATED_TO = {
    "linear": (
        0.2,
        "past it every confined specimen of the linear contact law measured had failed (runaway overlap, "
        "at 0.09 frictional to 0.18 frictionless)",
    ),
    "tatara": (0.6, _REACH["tatara"][1]),
}


def strain_reach(params: dict) -> tuple[float, str]:
    """(largest strain [-] a compression with these parameters can follow, why)."""
    law = params.get("contact_law", "linear")
    return _REACH.get(law, (0.9, "the compression scenario's max_strain bound"))


def simulated_to(params: dict) -> tuple[float, str]:
    """(strain [-] past which a compression with these parameters is not simulated, why)."""
    return _SIMULATED_TO.get(params.get("contact_law", "linear"), strain_reach(params))


def _reach_of(options) -> tuple[float, str, float, str]:
    """(reach of the widest model tried, why; reach of the baseline, why)."""
    base, why = strain_reach(options.fixed)
    names = options.candidates if options.candidates is not None else ()
    if options.candidates is None:
        from .candidates import CANDIDATES

        names = tuple(CANDIDATES)
    best, best_why = base, why
    if any(n in _LARGE_STRAIN_CANDIDATES for n in names):
        r, w = strain_reach({**options.fixed, "contact_law": "tatara"})
        if r > best:
            best, best_why = r, w
    return best, best_why, base, why


def fit_within_reach(ms: MeasuredSet, options) -> tuple[MeasuredSet, list[dict]]:
    """The measured set cut to the strain the widest model tried can follow, and what was cut.

    A test is cut at the first point past the reach (its later points, unloading included,
    followed a strain the model cannot reach). A test left with fewer than ``MIN_POINTS``
    loading points is dropped, with a note; if none is left, the diagnosis cannot run at all
    and a :class:`ParamError` says so.
    """
    if options.scenario != "compression":
        return ms, []
    reach, why, base, base_why = _reach_of(options)
    notes: list[dict] = []
    kept: list[MeasuredTest] = []
    for t in ms.tests:
        beyond = np.nonzero(t.strain > reach * (1 + 1e-9))[0]
        if base < t.max_strain and base < reach:
            notes.append(
                {
                    "test_id": t.id,
                    "kind": "strain",
                    "message": f"test {t.id}: the baseline ({options.fixed.get('contact_law', 'linear')} contacts) "
                    f"follows strain to {base:g} only ({base_why}); "
                    + (
                        "its modulus is fitted there and its points beyond count as misfits; candidates of its "
                        "contact law are not simulated (they cannot follow either)"
                        if getattr(options, "strategy", "") == "staged"
                        else "its samples past that fail and count as misfits"
                    )
                    + f", while a candidate that follows further is fitted to {reach:g}",
                }
            )
        if not len(beyond):
            kept.append(t)
            continue
        cut = int(beyond[0])
        part = MeasuredTest(t.id, t.strain[:cut], t.stress[:cut], t.path[:cut], dict(t.conditions))
        n_load = int(np.count_nonzero(part.path == "loading"))
        where = (
            f"strain {float(t.strain[cut]):.3g} to {t.max_strain:.3g} ({len(t.strain) - cut} of {len(t.strain)} points)"
        )
        if n_load < MIN_POINTS:
            notes.append(
                {
                    "test_id": t.id,
                    "kind": "strain",
                    "message": f"test {t.id}: left out: fewer than {MIN_POINTS} of its points lie within strain "
                    f"{reach:g}, the most any model tried can follow ({why})",
                }
            )
            continue
        notes.append(
            {
                "test_id": t.id,
                "kind": "strain",
                "message": f"test {t.id}: measured to strain {t.max_strain:.3g}, past what the model can follow "
                f"(strain {reach:g}: {why}); the diagnosis fits strain 0-{float(part.strain.max()):.3g} of it and "
                f"leaves out {where}",
            }
        )
        kept.append(part)
    if not kept:
        raise ParamError(
            "measured",
            f"every test runs past strain {reach:g} within its first {MIN_POINTS} points: the model cannot follow "
            f"any of it ({why})",
        )
    return MeasuredSet(kept, ms.source), notes


def unreached(result: dict) -> list[dict]:
    """After the run: tests whose every simulation failed, and measured stresses the fitted
    model does not come near (largest simulated stress below ``STRESS_SHORTFALL`` of the
    measured one over the fitted range)."""
    notes = []
    cands = result.get("candidates") or []
    for c in result.get("curves", []):
        tid = c["test_id"]
        meas = np.asarray(c["measured_Pa"], dtype=float)
        strain = np.asarray(c["strain"], dtype=float)
        for key, who, model in (
            ("baseline_Pa", "the calibrated baseline", result.get("baseline") or {}),
            ("extended_Pa", "the named cause", next((m for m in cands if m["name"] == result.get("cause")), {})),
        ):
            if key == "extended_Pa" and not result.get("cause"):
                continue
            sim = np.array([np.nan if v is None else v for v in c.get(key, [])], dtype=float)
            ok = np.isfinite(sim)
            reach = float(model.get("simulated_to_strain", np.inf))
            if reach < float(strain.max()):
                # simulated to its reach only (staged: past it the model would only fail)
                notes.append(
                    {
                        "test_id": tid,
                        "kind": "strain",
                        "message": f"test {tid}: {who} is simulated to strain {reach:g} of the "
                        f"{float(strain.max()):.3g} fitted (the range its contact law is fitted on): its points "
                        "beyond count as misfits",
                    }
                )
                inside = strain <= reach * (1 + 1e-9)
                meas_in = np.where(inside, meas, -np.inf)
                k = int(np.argmax(meas_in))
                if ok.any() and float(np.nanmax(sim)) < STRESS_SHORTFALL * float(meas[k]):
                    notes.append(
                        {
                            "test_id": tid,
                            "kind": "stress",
                            "message": f"test {tid}: within strain {reach:g} {who} reaches at most "
                            f"{float(np.nanmax(sim)):.3g} Pa where the measured curve reaches {float(meas[k]):.3g} Pa",
                        }
                    )
                continue
            if not ok.any():
                notes.append(
                    {
                        "test_id": tid,
                        "kind": "failed",
                        "message": f"test {tid}: every simulation of {who} failed; no simulated curve to compare "
                        "(see the engine's failure reasons: a specimen that cannot carry its weight, or overlaps past "
                        "the contact law's limit)",
                    }
                )
                continue
            if not ok.all():
                last = float(strain[ok].max())
                notes.append(
                    {
                        "test_id": tid,
                        "kind": "failed",
                        "message": f"test {tid}: {who}'s simulations end at strain {last:.3g} of the "
                        f"{float(strain.max()):.3g} fitted (a failure part-way: its points beyond count as misfits)",
                    }
                )
            k = int(np.argmax(meas))
            top = float(np.nanmax(sim))
            if top < STRESS_SHORTFALL * float(meas[k]):
                notes.append(
                    {
                        "test_id": tid,
                        "kind": "stress",
                        "message": f"test {tid}: {who} reaches at most {top:.3g} Pa where the measured curve reaches "
                        f"{float(meas[k]):.3g} Pa (at strain {float(strain[k]):.3g}): a stress the model cannot "
                        "reach within its calibration box",
                    }
                )
    return notes


def limits_markdown(result: dict) -> list[str]:
    """report.md's section on what the model cannot follow (nothing when it follows everything)."""
    notes = result.get("limits") or []
    if not notes:
        return []
    return ["## What the model cannot follow", ""] + [f"- {n['message']}" for n in notes] + [""]
