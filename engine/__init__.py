"""gelsweep engine: batched 2D DEM of hydrogel bioinks in NVIDIA Warp.

Pure functions of parameters → results; no web or SQL code here. Warp is imported
lazily (by the solver), so importing this package or the scenario registry is cheap.
"""

__version__ = "0.2.0"

__all__ = ["__version__", "run_cases"]


def run_cases(scenario: str, cases, device: str = "cpu", progress=None):
    """Run ``cases`` (list of :class:`gelsweep.engine.scenarios.Case`) of one scenario as one batch."""
    from . import scenarios

    return scenarios.get(scenario).run(cases, device=device, progress=progress)
