"""Synthetic "measured" data made by the engine, with an effect the analysis is not told about.

Used by the tests and the worked examples: the truth's parameters are applied on packings
(seeds) the analysis never uses, and multiplicative Gaussian noise is added per point.
"""

from __future__ import annotations

import tempfile

import numpy as np

from .analysis import EngineSimulator, _test_params
from .measured import MeasuredSet, MeasuredTest

__all__ = ["synthesize"]


def synthesize(
    fixed: dict,
    truth: dict,
    tests: list[dict],
    max_strain: float = 0.12,
    points: int = 30,
    seeds: tuple[int, ...] = (1000,),
    noise: float = 0.03,
    rng_seed: int = 7,
    device: str = "cpu",
    simulate=None,
    common_packings: bool = False,
    scenario: str = "compression",
) -> MeasuredSet:
    """Measured curves from the engine.

    ``fixed``: scenario parameters (SI) shared by every test; ``truth``: the hidden effect's
    parameters (and the baseline's true values); ``tests``: per test ``{"id", **conditions}``
    (conditions in SI, e.g. ``platen_speed`` [m/s]); ``noise``: relative standard deviation
    of the multiplicative noise per point [-]; ``common_packings``: make each (test, seed)
    packing first and load it as the analysis loads its own (re-settled at the test's
    contact law), so the data and the analysis share one specimen protocol.
    """
    sim = simulate or EngineSimulator(scenario, device)
    common_packings = common_packings and getattr(sim, "has_packings", True)
    rng = np.random.default_rng(rng_seed)
    strain = np.linspace(max_strain / points, max_strain, points)
    jobs, meta, params = [], [], []
    for t in tests:
        cond = {k: v for k, v in t.items() if k != "id"}
        probe = MeasuredTest(str(t["id"]), strain, np.ones_like(strain), None, cond)
        p = _test_params(probe, fixed, scenario)
        p.update(truth)
        params.append(p)
        meta.append((str(t["id"]), cond))
    with tempfile.TemporaryDirectory(prefix="gelsweep-synth-") as folder:
        paths = sim.make_packings(params, list(seeds), folder) if common_packings else None
        for k, p in enumerate(params):
            for q, s in enumerate(seeds):
                jobs.append((dict(p, packing=paths[k][q]) if paths else p, s))
        runs = sim(jobs, None)
    errors = getattr(sim, "errors", [None] * len(jobs))
    out = []
    for k, (tid, cond) in enumerate(meta):
        vals = []
        for q in range(k * len(seeds), (k + 1) * len(seeds)):
            r = runs[q]
            if r is None:
                raise RuntimeError(
                    f"synthetic test {tid}, seed {jobs[q][1]}: the simulation failed ({errors[q] or 'no reason given'})"
                )
            vals.append(np.interp(strain, r[0], r[1], right=np.nan))
        stress = np.mean(vals, axis=0)
        if not np.all(np.isfinite(stress)):
            raise RuntimeError(f"synthetic test {tid}: the simulation stopped before strain {max_strain}")
        stress = stress * (1.0 + noise * rng.standard_normal(len(stress)))
        out.append(MeasuredTest(tid, strain.copy(), stress, None, cond))
    return MeasuredSet(out, source="synthetic")
