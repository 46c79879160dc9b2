"""A tiny stand-in scenario for unit tests: the engine's real material parameter table, a trivial runner.

Its metrics are closed-form in the parameters (so tests can check them), and it counts its runs.
"""

from __future__ import annotations

from gelsweep.engine.params import Param, material_params
from gelsweep.engine.scenarios.base import CaseResult, Scenario, require


class FakeScenario(Scenario):
    name = "fake"
    description = "closed-form stand-in: modulus_Pa = 1000·cor·(1 + seed)"
    params = material_params() + (
        Param("particles", 50, "-", "number of particles", int, low=2, high=10_000),
        Param("radius", 5e-4, "m", "particle radius", float, low=0.0, low_open=True),
        Param("container", 1e-2, "m", "container width", float, low=0.0, low_open=True),
    )
    series_columns = {"stress_strain": ("strain", "stress_Pa")}

    def __init__(self, fail_cor: float | None = None):
        self.runs: list[list[str]] = []
        self.fail_cor = fail_cor

    def check(self, p):
        require(
            2 * p["radius"] < p["container"],
            "radius",
            f"a particle of radius {p['radius']:g} m cannot fit the container",
        )

    def batch_key(self, p):
        return f"fake:{p['particles']}"

    def run(self, cases, device="cpu", progress=None):
        self.runs.append([c.id for c in cases])
        out = []
        for k, c in enumerate(cases):
            if progress:
                progress((k + 1) / len(cases), "fake")
            if self.fail_cor is not None and c.params["cor"] == self.fail_cor:
                # like a compression case failing while loading: its curve to the failure
                out.append(
                    CaseResult(
                        c.id,
                        c.params,
                        c.seed,
                        "failed",
                        "blew up (fake)",
                        {"failed_at_strain": 0.01},
                        {"stress_strain": {"strain": [0.0, 0.01], "stress_Pa": [0.0, 7.0]}},
                    )
                )
                continue
            e = 1000.0 * c.params["cor"] * (1 + c.seed)
            strain = [0.0, 0.01, 0.02]
            out.append(
                CaseResult(
                    c.id,
                    c.params,
                    c.seed,
                    "done",
                    None,
                    {"modulus_Pa": e, "peak_stress_Pa": 0.02 * e, "porosity": 0.2, "wall_time_s": 0.001},
                    {"stress_strain": {"strain": strain, "stress_Pa": [e * s for s in strain]}},
                )
            )
        return out


def slowed(fake: FakeScenario, seconds: float) -> FakeScenario:
    """Make each of the fake's batches take ``seconds``, so concurrent workers interleave."""
    import time

    run = fake.run

    def slow_run(cases, **kw):
        time.sleep(seconds)
        return run(cases, **kw)

    fake.run = slow_run
    return fake


def drain_concurrently(workers, timeout_s: float = 60.0) -> None:
    """Run every worker in its own thread until none finds a case to claim."""
    import threading

    def drain(w):
        while w.run_once():
            pass

    threads = [threading.Thread(target=drain, args=(w,)) for w in workers]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout_s)
